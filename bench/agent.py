"""A simulated agent that executes HeroDB's plans in the ground-truth world of a procedural
house.

The agent grounds the instruction on the *built* scene, asks for a (refined) path to the
grounded object that ends with a straight approach to it (`approach=True`: from the last
waypoint towards the object's centre as far as the robot fits on the floor map), and walks it
in 5 cm steps. Each step is checked against the ground truth:
- an obstacle (carton, screen, trolley, ball, or a fixed look-alike) within the agent radius
  blocks a step that comes closer to it (stepping away is free); if the plan said to move that obstacle and it is truly movable, the agent pushes
  it away and walks on; if the obstacle is fixed the push fails;
- a wall or piece of furniture blocks it only if the step lands inside it (the built map is a
  reconstruction, so grazing a wall by a few centimetres is not a collision);
- every push outcome goes to the database through `report_push` (`Scene.report_interaction`
  where the store has it: a failed push marks the object fixed in a new scene version, and the
  agent replans on that version, where the obstacle has no interactive node any more); when
  blocked by anything else (or a failed push that could not be recorded) the agent replans from
  where it stands with the nav nodes at the blockage avoided, up to `max_replans` times.
It stops at the end of its path. Success (the paper's rule, `planner.metrics`): stopping within
1.5 m of the target's centre; `success_footprint` is the looser variant, within 1.5 m of its
footprint.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bench.tasks import SUCCESS_RADIUS, Task, box_distance, centre_distance
from herodb.errors import HeroDBError
from planner import metrics
from ingest.sources.synthetic.ground_truth import AGENT_RADIUS, grid, occupied
from ingest.sources.synthetic.model import Furniture, House, Obstacle

STEP = 0.05
PUSH_REACH = 1.0      # a planned interaction within this of an obstacle means "move it"


@dataclass
class Outcome:
    success: bool
    path_length: float
    nav_error: float
    spl: float
    pushes: int = 0
    failed_pushes: int = 0
    replans: int = 0
    grounded_label: str | None = None
    success_footprint: bool = False
    scene: object = None                  # the scene version the episode ended on
    trace: list[tuple[float, float, float]] = field(default_factory=list)
    note: str = ""


class World:
    """Ground-truth collision checks for one floor of a house, with obstacles moved or not."""

    def __init__(self, house: House, floor: int) -> None:
        self.house, self.floor = house, floor
        self.grid = grid(house)
        self.moved: set[int] = set()
        self._occupied: dict[frozenset, np.ndarray] = {}
        self.obstacles = [o for o in house.obstacles if o.floor == floor]

    def blocker(self, x: float, y: float, frm: np.ndarray | None = None
                ) -> Furniture | str | None:
        """What stops the agent stepping to (x, y) (from `frm`): an obstacle within the agent
        radius that the step comes closer to (an agent touching one may back away), a
        'structure' cell, or None."""
        for o in self.obstacles:
            d = box_distance(x, y, o)
            if o.instance_id not in self.moved and d < AGENT_RADIUS and (
                    frm is None or d < box_distance(frm[0], frm[1], o)):
                return o
        key = frozenset(self.moved)
        if key not in self._occupied:
            self._occupied[key] = occupied(self.house, self.floor, sorted(self.moved))
        occ = self._occupied[key]
        r = int(np.floor((y - self.grid.origin[1]) / self.grid.res))
        c = int(np.floor((x - self.grid.origin[0]) / self.grid.res))
        if not (0 <= r < occ.shape[0] and 0 <= c < occ.shape[1]) or occ[r, c]:
            return "structure"
        return None


def live_updates(scene) -> bool:
    """Whether this store records interaction outcomes (`Scene.report_interaction`)."""
    return callable(getattr(scene, "report_interaction", None))


def report_push(scene, object_id: int, succeeded: bool, new_centroid=None):
    """Report one push outcome to the database; the scene version to plan on next (the same
    one when the store cannot record interactions)."""
    if not live_updates(scene):
        return scene
    version = scene.report_interaction(object_id, succeeded, new_centroid=new_centroid)
    return scene.db.scene(scene.name, version=version)


def run_episode(scene, house: House, task: Task, *, interactive: bool,
                max_replans: int = 5) -> Outcome:
    world = World(house, task.floor)
    pos = np.asarray(task.start, float)
    trace = [tuple(pos)]
    walked, pushes, failed, replans = 0.0, 0, 0, 0
    try:
        grounded = scene.ground(task.instruction)
    except HeroDBError as exc:
        return _finish(task, pos, walked, trace, note=f"grounding failed: {exc}", scene=scene)
    if not grounded.objects:
        return _finish(task, pos, walked, trace, note="nothing grounded", scene=scene)
    best = grounded.objects[0]
    goal = np.asarray(best.centroid, float)
    # OMPL's draws repeat per episode (both methods alike), whichever process runs it
    refine_seed = task.house_seed * 1000 + task.index
    avoid: set[int] = set()
    note = ""
    while True:
        try:
            plan = scene.plan_path(pos, goal, interactive=interactive, refine=True,
                                   approach=True, connect_ends=True, avoid=sorted(avoid),
                                   refine_seed=refine_seed)
        except HeroDBError as exc:
            note = f"planning failed: {exc}"
            break
        if not plan.reachable:
            note = "no path"
            break
        planned = {i.object_id: np.asarray(i.position, float) for i in plan.interactions}
        points = np.vstack([pos, _ahead(pos, np.asarray(plan.waypoints, float))])
        stop = _walk(world, points, planned, interactive)
        walked += stop.walked
        trace += stop.trace
        pos = stop.position
        planned_on = scene
        for object_id, ok in stop.outcomes:
            scene = report_push(scene, object_id, ok)
        pushes += sum(ok for _, ok in stop.outcomes)
        if stop.blocked_at is None:
            break
        failed += sum(not ok for _, ok in stop.outcomes)
        replans += 1
        # blocked by a failed push that the database recorded: the new version has no node for
        # that obstacle, so nothing needs avoiding (avoiding the nodes near it may cut the way
        # round it)
        reported = bool(stop.outcomes) and not stop.outcomes[-1][1] and scene is not planned_on
        if not reported:
            avoid |= _nodes_near(planned_on, plan, stop.blocked_at)
        if scene is not planned_on:      # a node the new version dropped needs no avoiding
            avoid &= set(scene.nav_graph().ids.tolist())
        if replans > max_replans:
            note = "gave up after replanning"
            break
    out = _finish(task, pos, walked, trace, note=note, scene=scene)
    out.pushes, out.failed_pushes, out.replans = pushes, failed, replans
    out.grounded_label = best.label
    return out


@dataclass
class _Stop:
    position: np.ndarray
    walked: float
    trace: list
    outcomes: list[tuple[int, bool]] = field(default_factory=list)  # (object id, push succeeded)
    blocked_at: np.ndarray | None = None


def _walk(world: World, points: np.ndarray, planned: dict[int, np.ndarray], interactive: bool
          ) -> _Stop:
    """Walk the polyline until something stops the agent. A truly movable obstacle within
    PUSH_REACH of a planned interaction is pushed away; a fixed one there is a failed push."""
    pos, walked, trace, outcomes = points[0].copy(), 0.0, [], []
    for a, b in zip(points[:-1], points[1:]):
        seg = b - a
        n = max(1, int(np.ceil(np.linalg.norm(seg[:2]) / STEP)))
        for t in np.linspace(0, 1, n + 1)[1:]:
            p = a + t * seg
            hit = world.blocker(p[0], p[1], pos)
            target = _planned_for(hit, planned) if interactive else None
            if target is not None:
                outcomes.append((target, hit.movable))
                if not hit.movable:
                    return _Stop(pos, walked, trace, outcomes, p)
                world.moved.add(hit.instance_id)
                hit = None
            if hit is not None:
                return _Stop(pos, walked, trace, outcomes, p)
            walked += float(np.linalg.norm(p - pos))
            pos = p
        trace.append(tuple(pos))
    return _Stop(pos, walked, trace, outcomes)


def _ahead(pos: np.ndarray, waypoints: np.ndarray) -> np.ndarray:
    """The waypoints from the first one farther than the agent radius from `pos` (the node the
    start snapped to may lie a few centimetres behind the agent, e.g. against the obstacle a
    push just failed on), the last one always kept."""
    far = np.linalg.norm(waypoints[:, :2] - pos[:2], axis=1) > AGENT_RADIUS
    first = int(np.argmax(far)) if far.any() else len(waypoints) - 1
    return waypoints[first:]


def _planned_for(hit, planned: dict[int, np.ndarray]) -> int | None:
    """The built object the plan meant to move at the obstacle `hit` (nearest within reach)."""
    if not isinstance(hit, Obstacle) or not planned:
        return None
    c = np.asarray(hit.centroid[:2])
    oid, d = min(((o, float(np.linalg.norm(q[:2] - c))) for o, q in planned.items()),
                 key=lambda t: t[1])
    return oid if d < PUSH_REACH else None


def _nodes_near(scene, plan, point: np.ndarray, radius: float = 0.75) -> set[int]:
    """The nav nodes of the plan within `radius` of the blockage (at least the nearest)."""
    graph = scene.nav_graph()
    ids = np.asarray(plan.node_ids, np.int64)
    xyz = graph.xyz[graph.index_of(ids)]
    d = np.linalg.norm(xyz[:, :2] - point[:2], axis=1)
    near = set(ids[d < radius].tolist())
    return near or {int(ids[np.argmin(d)])}


def _finish(task: Task, pos: np.ndarray, walked: float, trace: list, note: str = "",
            scene=None) -> Outcome:
    ne = centre_distance(pos[0], pos[1], task.target)
    success = metrics.success(pos[:2], np.asarray(task.target.centroid[:2]), SUCCESS_RADIUS)
    spl = (task.oracle_length / max(task.oracle_length, walked)) if success else 0.0
    return Outcome(success, walked, ne, spl, trace=trace, note=note, scene=scene,
                   success_footprint=box_distance(pos[0], pos[1], task.target) <= SUCCESS_RADIUS)
