"""Path queries on a stored scene: load its nav graph for the planner, resolve start and goal,
plan, and refine with OMPL on the stored floor map."""
from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

import planner
from herodb.errors import DeadlineExceeded, FailedPrecondition, InvalidArgument, NotFound
from planner.errors import PlanDeadline, PlannerInputError

if TYPE_CHECKING:
    from herodb.scene import Scene

PLAN_OPTIONS = ("max_interactions", "forbidden_categories", "cost_scale", "interaction_costs",
                "heuristic", "goal_radius")


def load_nav_graph(scene: "Scene") -> planner.NavGraph:
    nodes = scene.table("navnodes").to_pydict()
    if not nodes["navnode_id"]:
        raise FailedPrecondition(f"scene {scene.name!r} v{scene.version} has no navigation graph")
    objects = scene.table("objects").select(["object_id", "label", "interaction_cost",
                                             "movability_score"]).to_pydict()
    label_of = dict(zip(objects["object_id"], objects["label"]))
    cost_of = dict(zip(objects["object_id"], objects["interaction_cost"]))
    # the verifier's P(movable) prices the obstacle's node (planner.costs.expected_cost); a
    # score outside 0..1 (not a probability) counts as certain
    p_of = {o: p for o, p in zip(objects["object_id"], objects["movability_score"])
            if p is not None and 0 <= p <= 1}
    edges = scene.table("edges").to_pydict()
    keep = [i for i, k in enumerate(edges["kind"]) if k in ("nav", "stairs", "interacts")]
    obj = [o if o is not None else -1 for o in nodes["object_id"]]
    cost = [cost_of.get(o) for o in obj]
    ids = np.asarray(nodes["navnode_id"], np.int64)
    xyz = np.column_stack([nodes["x"], nodes["y"], nodes["z"]]).astype(np.float64)
    pairs = np.asarray([[edges["src"][i], edges["dst"][i]] for i in keep], np.int64).reshape(-1, 2)
    return planner.NavGraph.from_arrays(
        ids, xyz, np.asarray(nodes["floor_id"], np.int64), pairs,
        lengths=_lengths([edges["length"][i] for i in keep], ids, xyz, pairs),
        edge_kind=np.asarray([edges["kind"][i] for i in keep], dtype=object),
        kind=np.asarray(nodes["kind"], dtype=object),
        object_id=np.asarray(obj, np.int64),
        object_label=np.asarray([label_of.get(o) or "" for o in obj], dtype=object),
        interaction_cost=np.asarray([c if c is not None else np.nan for c in cost], np.float64),
        movability=np.asarray([p_of.get(o, np.nan) for o in obj], np.float64),
        clearance=np.asarray([c if c is not None else np.nan for c in nodes["clearance"]],
                             np.float64))


def _lengths(stored: list, ids: np.ndarray, xyz: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Stored edge lengths, with the 3D distance where none was stored."""
    row = {int(n): i for i, n in enumerate(ids)}
    out = np.empty(len(pairs))
    for e, (length, (a, b)) in enumerate(zip(stored, pairs)):
        out[e] = length if length is not None else np.linalg.norm(xyz[row[a]] - xyz[row[b]])
    return out


def resolve_endpoint(scene: "Scene", value: Any, field: str) -> int | np.ndarray:
    """A nav node id stays an id; another node's id, a point or a text becomes a point."""
    if isinstance(value, str):
        hits = scene.ground(value)
        if not hits.objects:
            raise NotFound(f"{field}: nothing in scene {scene.name!r} matches {value!r}")
        return np.asarray(hits.objects[0].centroid, np.float64)
    if isinstance(value, (int, np.integer)):
        try:
            scene.nav_graph().row(int(value))    # a nav node: a dict lookup, cached per graph
            return int(value)
        except PlannerInputError:
            pass
        rows = scene.db.cursor().execute(
            "SELECT position FROM store.nodes WHERE scene_id = ? AND version = ? AND node_id = ?",
            [scene.scene_id, scene.version, int(value)]).fetchall()
        if not rows or rows[0][0] is None or None in rows[0][0]:
            raise NotFound(f"{field}: node {value} is not in scene {scene.name!r} or has no "
                           "position")
        return np.asarray(rows[0][0], np.float64)
    point = np.asarray(value, dtype=np.float64).reshape(-1)
    if point.size != 3 or not np.isfinite(point).all():
        raise InvalidArgument(f"must be a node id, a text, or a finite (x, y, z) point; got "
                              f"{value!r}", field=field)
    return point


def plan_path(scene: "Scene", start: Any, goal: Any, *, interactive: bool = True,
              refine: bool = False, deadline: float | None = None, robot_radius: float = 0.2,
              refine_time: float = 1.0, avoid: Sequence[int] = (), approach: bool = False,
              **options) -> planner.PathResult:
    """Plan on the scene's nav graph; `avoid` names nav nodes to leave out (a robot that found
    a passage blocked replans with it); with `approach`, a path to a point (or a text) ends
    with a straight leg from the last waypoint towards it, as far as the robot fits on the
    floor map (`planner.approach_goal`), and any waypoint within `goal_radius` metres of the
    goal (1 unless given) will do as the graph path's end: the cheapest to reach."""
    unknown = set(options) - set(PLAN_OPTIONS)
    if unknown:
        raise InvalidArgument(f"unknown path option(s) {sorted(unknown)}; options: "
                              f"{', '.join(PLAN_OPTIONS)}", field="options")
    if approach:
        options.setdefault("goal_radius", 1.0)
    graph = scene.nav_graph()
    if len(avoid):
        graph = graph.subgraph(~np.isin(graph.ids, np.asarray(list(avoid), np.int64)))
    s, g = resolve_endpoint(scene, start, "start"), resolve_endpoint(scene, goal, "goal")
    try:
        result = planner.plan(graph, s, g, interactive=interactive, deadline=deadline, **options)
    except PlannerInputError as exc:
        raise InvalidArgument(str(exc)) from None
    except PlanDeadline:
        raise DeadlineExceeded("the path search ran past the deadline") from None
    if refine and result.reachable and len(result.waypoints) > 1:
        result = _refine(scene, graph, result, robot_radius, refine_time, deadline)
    if approach and result.reachable and not isinstance(g, int):
        result = _approach(scene, graph, result, g, robot_radius)
    return result


def _moved_footprints(scene: "Scene", result: planner.PathResult) -> list[np.ndarray]:
    """The top-down boxes of the objects the path moves (free for the robot once moved)."""
    moved = {i.object_id for i in result.interactions}
    if not moved:
        return []
    boxes = scene.table("objects").select(["object_id", "bbox_min", "bbox_max"]).to_pylist()
    return [np.array([[b["bbox_min"][0], b["bbox_min"][1]], [b["bbox_max"][0], b["bbox_min"][1]],
                      [b["bbox_max"][0], b["bbox_max"][1]], [b["bbox_min"][0], b["bbox_max"][1]]])
            for b in boxes if b["object_id"] in moved]


def _approach(scene: "Scene", graph: planner.NavGraph, result: planner.PathResult,
              goal: np.ndarray, robot_radius: float) -> planner.PathResult:
    try:
        fmap = scene.floor_map(int(graph.floor[graph.index_of(result.node_ids[-1])]))
    except NotFound:           # no floor map (a connectivity-graph import): the graph path stays
        return result
    return planner.approach_goal(result, goal, fmap.occupancy, fmap.resolution, fmap.origin,
                                 robot_radius=robot_radius,
                                 free_footprints=_moved_footprints(scene, result))


def _refine(scene: "Scene", graph: planner.NavGraph, result: planner.PathResult,
            robot_radius: float, refine_time: float, deadline: float | None
            ) -> planner.PathResult:
    floors = set(graph.floor[graph.index_of(result.node_ids)].tolist())
    if len(floors) != 1:
        result.message = "refinement is per floor; this path crosses floors, coarse path kept"
        result.refine_failed = True
        return result
    try:
        fmap = scene.floor_map(floors.pop())
    except NotFound as exc:      # e.g. a Spark-DSG import whose places carry no free radius
        result.message = f"{exc}: nothing to refine in, coarse path kept"
        result.refine_failed = True
        return result
    footprints = _moved_footprints(scene, result)
    if deadline is not None:
        refine_time = max(0.05, min(refine_time, deadline - time.monotonic()))
    return planner.refine_path(result, fmap.occupancy, fmap.resolution, fmap.origin,
                               robot_radius=robot_radius, free_footprints=footprints,
                               time_limit=refine_time)
