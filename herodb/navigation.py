"""Path queries on a stored scene: load its nav graph for the planner, resolve start and goal,
plan, and refine with OMPL on the stored floor map."""
from __future__ import annotations

import dataclasses
import math
import time
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

import planner
from herodb.errors import DeadlineExceeded, FailedPrecondition, InvalidArgument, NotFound
from planner.errors import PlanDeadline, PlannerInputError
from planner.refine import path_is_free

if TYPE_CHECKING:
    from herodb.scene import Scene

ENDS_REACH = 3.0        # metres: how far `connect_ends` looks for nodes in sight of start and goal
START_SNAP = 0.5        # metres a start inside an obstacle's robot-radius margin may step out
LINK_MARGIN = 0.1       # metres of clearance its straight links keep beyond the robot radius
                        # (graph edges keep to the middle; a built box may be smaller than the thing)
UNKNOWN = 255           # floor-map occupancy of cells the scan never saw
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
    if point.size != 3 or not all(map(math.isfinite, point.tolist())):
        raise InvalidArgument(f"must be a node id, a text, or a finite (x, y, z) point; got "
                              f"{value!r}", field=field)
    return point


def plan_path(scene: "Scene", start: Any, goal: Any, *, interactive: bool = True,
              refine: bool = False, deadline: float | None = None, robot_radius: float = 0.2,
              refine_time: float = 1.0, avoid: Sequence[int] = (), approach: bool = False,
              connect_ends: bool = False, refine_seed: int | None = None,
              **options) -> planner.PathResult:
    """Plan on the scene's nav graph; `avoid` names nav nodes to leave out (a robot that found
    a passage blocked replans with it); with `approach`, a path to a point (or a text) ends
    with a straight leg from the last waypoint towards it, as far as the robot fits on the
    floor map (`planner.approach_goal`), and any waypoint within `goal_radius` metres of the
    goal (1 unless given) will do as the graph path's end: the cheapest to reach. With
    `connect_ends`, when that path ends farther than `goal_radius` from a goal point, the
    start point may begin at any node within ENDS_REACH metres that the robot reaches in a
    straight line on the floor map, and, if the path still ends that far, the goal may be
    reached by a straight leg from any node within ENDS_REACH whose leg ends within
    `goal_radius` of it (the nearest end of the three plans wins); interactive nodes
    included, unknown cells counted free (the robot stands at the start; the scan saw the
    goal): by default the start snaps to the nearest waypoint, which may lie
    in a fragment of the graph that leads nowhere, and a goal in a room the scan saw only in
    part ends at the nearest waypoint, which may be behind a wall. With `connect_ends` the
    start is also joined when the straight line to the node it snapped to crosses something
    on the floor map (a wall, furniture): then to the nodes it reaches
    along the free cells of the floor map within ENDS_REACH metres of path, a start in the
    margin first stepping to the nearest free cell within START_SNAP metres; the result's
    message says so, `start_snap` is the distance to its first waypoint. `refine_seed` (an
    int >= 0) makes the OMPL refinement repeatable: the same scene version, query and seed give
    the same path (`planner.refine_path`)."""
    if refine_seed is not None and not (isinstance(refine_seed, (int, np.integer))
                                        and not isinstance(refine_seed, bool) and refine_seed >= 0):
        raise InvalidArgument(f"must be an int >= 0, got {refine_seed!r}", field="refine_seed")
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
    radius = options.get("goal_radius") or 1.0
    result = _plan(scene, graph, s, g, (), interactive, refine, approach, robot_radius,
                   (refine_time, refine_seed), deadline, options)
    if connect_ends and not isinstance(s, int) and not _start_in_sight(scene, graph, s, result):
        other = _plan(scene, graph, s, g, ("start",), interactive, refine, approach,
                      robot_radius, (refine_time, refine_seed), deadline, options)
        if other.reachable and _gap(other, g) <= max(radius, _gap(result, g)):
            result = other
    for ends in (("start",), ("start", "goal")) if connect_ends and not isinstance(g, int) else ():
        if _gap(result, g) <= radius:
            break
        # the path ends far from the goal: join the start, then the goal too, to nodes in sight
        other = _plan(scene, graph, s, g, ends, interactive, refine, approach, robot_radius,
                      (refine_time, refine_seed), deadline, options)
        if _gap(other, g) < _gap(result, g):
            result = other
    return result


def _start_in_sight(scene: "Scene", graph: planner.NavGraph, start: np.ndarray,
                    result: planner.PathResult) -> bool:
    """Whether the straight line from `start` to the path's first waypoint crosses nothing
    the floor map holds (a wall, furniture; unknown cells free). A line that only grazes
    an obstacle's margin is left alone: a robot that just pushed against an obstacle stands
    in its margin, and the node it snapped to is a step away (True when there is no path or
    no floor map to tell)."""
    if not result.reachable or not len(result.waypoints) or not result.node_ids:
        return True
    try:
        fmap = scene.floor_map(int(graph.floor[graph.index_of(result.node_ids[0])]))
    except NotFound:
        return True
    first = np.asarray(result.waypoints[0], float)[:2]
    return path_is_free(np.array([start[:2], first]), _known_occupancy(fmap) != 0,
                        fmap.resolution, fmap.origin)


def _known_occupancy(fmap) -> np.ndarray:
    """The floor map's occupancy with the cells the scan never saw counted free."""
    return np.where(np.asarray(fmap.occupancy) == UNKNOWN, 0, fmap.occupancy)


def _gap(result: planner.PathResult, goal: np.ndarray) -> float:
    """How far (2-D) the path ends from the goal point (inf if there is no path)."""
    if not result.reachable or not len(result.waypoints):
        return float("inf")
    return float(np.linalg.norm(np.asarray(result.waypoints[-1])[:2] - np.asarray(goal)[:2]))


def _plan(scene: "Scene", graph: planner.NavGraph, s: Any, g: Any, ends: tuple[str, ...],
          interactive: bool, refine: bool, approach: bool, robot_radius: float,
          refining: tuple[float, int | None], deadline: float | None,
          options: dict) -> planner.PathResult:
    """Plan with the `ends` ("start", "goal") joined to the nodes in sight, then refine
    (`refining`: time limit, seed) and approach (`plan_path`)."""
    joined = _join_ends(scene, graph, s, g, robot_radius, options.get("goal_radius") or 1.0,
                        ends) if ends else None
    try:
        result = None
        if joined is not None:
            result = _unjoin(planner.plan(joined.graph, joined.start, joined.goal,
                                          interactive=interactive, deadline=deadline, **options),
                             joined)
        if result is None:
            result = planner.plan(graph, s, g, interactive=interactive, deadline=deadline, **options)
    except PlannerInputError as exc:
        raise InvalidArgument(str(exc)) from None
    except PlanDeadline:
        raise DeadlineExceeded("the path search ran past the deadline") from None
    if refine and result.reachable and len(result.waypoints) > 1:
        result = _refine(scene, graph, result, robot_radius, *refining, deadline)
    if approach and result.reachable and not isinstance(g, int):
        result = _approach(scene, graph, result, g, robot_radius)
    return result


@dataclasses.dataclass
class _Joined:
    """The nav graph with a start node and/or a goal node added, and how to undo them."""
    graph: planner.NavGraph
    start: Any                       # the start node's id, or the start as given
    goal: Any
    start_id: int | None = None
    goal_id: int | None = None
    goal_point: np.ndarray | None = None
    leg_ends: dict[int, np.ndarray] = dataclasses.field(default_factory=dict)  # node -> goal leg end
    start_legs: dict[int, np.ndarray] = dataclasses.field(default_factory=dict)  # node -> raster leg
    start_step: float = 0.0          # the step out of an obstacle's margin those legs begin with


def _join_ends(scene: "Scene", graph: planner.NavGraph, start: Any, goal: Any,
               robot_radius: float, goal_radius: float, ends: tuple[str, ...]) -> _Joined | None:
    """`graph` with the start point joined to the nodes `planner.start_links` finds and the goal
    point to those `planner.goal_links` finds (legs ending within `goal_radius`), on the floor
    map with unknown cells counted free; None when neither joins anything."""
    if not len(graph):
        return None
    boxes = {b["object_id"]: np.array([b["bbox_min"][:2], b["bbox_max"][:2]])
             for b in scene.table("objects").select(["object_id", "bbox_min", "bbox_max"]).to_pylist()
             if b["bbox_min"] is not None}
    out = _Joined(graph, start, goal)
    new_id = int(graph.ids.max()) + 1
    for end, point in (("start", start), ("goal", goal)):
        if end not in ends or isinstance(point, int):
            continue
        floor = graph.floor_of_point(point)
        try:
            fmap = scene.floor_map(int(floor))
        except NotFound:
            continue
        args = (point, _known_occupancy(fmap), fmap.resolution, fmap.origin)
        clear = robot_radius + LINK_MARGIN
        if end == "start":
            rows, legs = planner.start_links(graph, *args, robot_radius=clear,
                                             reach=ENDS_REACH, footprints=boxes)
            # nodes reached only round an obstacle (or out of its margin): along the free cells,
            # an obstacle's node also across the obstacle's own box
            more, more_legs, polylines, out.start_step = planner.raster_start_links(
                graph, *args, robot_radius=clear, reach=ENDS_REACH, snap=START_SNAP,
                footprints=boxes)
            new = ~np.isin(more, rows)
            out.start_legs = {int(graph.ids[r]): np.column_stack([xy, np.full(len(xy), graph.xyz[r, 2])])
                              for r, xy, k in zip(more, polylines, new) if k}
            rows, legs = np.concatenate([rows, more[new]]), np.concatenate([legs, more_legs[new]])
        else:
            rows, legs, leg_ends = planner.goal_links(graph, *args, robot_radius=clear,
                                                      reach=ENDS_REACH, within=goal_radius,
                                                      footprints=boxes)
        if not len(rows):
            continue
        node = planner.NavGraph.from_arrays([new_id], [point], [floor], np.zeros((0, 2), np.int64))
        ids = graph.ids[rows]
        out.graph = out.graph.merge(node).add_edges(np.c_[np.full(len(rows), new_id), ids],
                                                    lengths=legs)
        setattr(out, end, new_id)
        setattr(out, f"{end}_id", new_id)
        if end == "goal":
            out.goal_point = point
            out.leg_ends = {int(i): np.array([*e, graph.xyz[r, 2]])
                            for i, r, e in zip(ids, rows, leg_ends)}
        new_id += 1
    return out if out.start_id is not None or out.goal_id is not None else None


def _unjoin(result: planner.PathResult, joined: _Joined) -> planner.PathResult | None:
    """A path on the joined graph as a path on the scene's graph: the start node's straight leg
    becomes the start snap, the goal node becomes the end of its leg (a last waypoint with no
    node id, like `planner.approach_goal`'s); None when nothing of the scene's graph is on it
    (the plain plan answers then)."""
    ids = list(result.node_ids)
    real = [i for i in ids if i not in (joined.start_id, joined.goal_id)]
    if not result.reachable or not real:
        return None
    wp, length, cost, snap = result.waypoints, result.length, result.cost, result.start_snap
    goal_snap, message = result.goal_snap, result.message
    if ids[0] == joined.start_id:
        leg = joined.start_legs.get(ids[1])
        if leg is not None:         # the raster leg's corners become the first waypoints
            wp = np.vstack([wp[:1], leg[1:-1], wp[1:]])
            message = _joined_note(message, ids[1], leg, joined.start_step)
        snap = float(np.linalg.norm(wp[1, :2] - wp[0, :2]))
        wp, ids, length, cost = wp[1:], ids[1:], length - snap, cost - snap
    if ids[-1] == joined.goal_id:
        end = joined.leg_ends[ids[-2]]
        wp, ids = np.vstack([wp[:-1], end]), ids[:-1]      # a waypoint with no node, as an approach leg
        goal_snap = float(np.linalg.norm(end[:2] - np.asarray(joined.goal_point)[:2]))
    return dataclasses.replace(result, waypoints=wp, node_ids=ids, length=length, cost=cost,
                               start_snap=snap, goal_snap=goal_snap, message=message)


def _joined_note(message: str, node: int, leg: np.ndarray, step: float) -> str:
    length = float(np.linalg.norm(np.diff(leg[:, :2], axis=0), axis=1).sum())
    note = (f"start joined to nav node {node} by a {length:.2f} m path round the obstacles"
            + (f", first stepping {step:.2f} m out of an obstacle's margin" if step else ""))
    return f"{message}; {note}" if message else note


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
            robot_radius: float, refine_time: float, seed: int | None,
            deadline: float | None) -> planner.PathResult:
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
                               time_limit=refine_time, seed=seed)
