"""OMPL refinement of a coarse graph path in the continuous free space of one floor.

The occupancy raster (nonzero = occupied; raster convention of `planner.voronoi`) is cleared
inside the footprints of the obstacles the path moves, then inflated by the robot radius (a cell
is blocked when its centre is closer than `robot_radius` to an occupied cell centre, or outside
the raster; Voronoi waypoints with clearance >= robot_radius are therefore free). Each coarse segment whose straight line is collision free is kept; each other segment
is replanned with RRTConnect between its end waypoints, inside a corridor of `corridor` metres
around the coarse path. The joined path is then shortcut and smoothed by OMPL's PathSimplifier
(if that result fails our check below, a greedy shortcut under our check replaces it).
The result is accepted only if every segment passes our own exact check (every raster cell it
crosses is free)
and it is at most `tolerance` (relative) + 0.05 m longer than the coarse path; otherwise, or
when a waypoint itself is blocked, or the time runs out, the coarse result comes back with
`refine_failed=True` and a message. The whole call is bounded by `time_limit` seconds.
OMPL samples at random: pass `seed` for a repeatable result (`refine_path`).
"""
from __future__ import annotations

import contextlib
import dataclasses
import math
import threading
import time
from typing import Any, Callable, Iterator, Sequence

import numpy as np
from scipy import ndimage
from skimage.graph import MCP_Geometric
from skimage.measure import points_in_poly

from .errors import PlannerInputError
from .paths import PathResult
from .raster import cells, segment_points

ABS_TOLERANCE = 0.05    # metres a refined path may exceed the coarse one, on top of `tolerance`
_OMPL_LOCK = threading.Lock()
GRID_DETOUR = math.sqrt(2)   # a 4-connected grid geodesic is at most this times the straight line


def _footprint_polygon(fp: Any) -> np.ndarray:
    """A K x 2 polygon from a polygon or from anything with `position` and `half_extents`."""
    if hasattr(fp, "half_extents"):
        he = np.asarray(fp.half_extents, float)
        if he.ndim == 2:
            return he
        c = np.asarray(fp.position, float)[:2]
        return c + np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * he
    poly = np.asarray(fp, float)
    if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3:
        raise PlannerInputError("free_footprints", f"expected K x 2 polygons (K >= 3), got shape {poly.shape}")
    return poly


def blocked_grid(occupancy: np.ndarray, resolution: float, origin: tuple[float, float],
                 robot_radius: float, free_footprints: Sequence[Any] = ()) -> np.ndarray:
    """Cells the robot centre may not occupy (module doc)."""
    occ = np.asarray(occupancy) != 0
    if occ.ndim != 2:
        raise PlannerInputError("occupancy", f"expected an H x W raster, got shape {occ.shape}")
    h, w = occ.shape
    occ = occ.copy()
    for fp in free_footprints:
        poly = _footprint_polygon(fp)
        c0, r0 = np.floor((poly.min(0) - origin) / resolution).astype(int)
        c1, r1 = np.ceil((poly.max(0) - origin) / resolution).astype(int)
        r0, c0, r1, c1 = max(r0, 0), max(c0, 0), min(r1, h), min(c1, w)
        if r1 <= r0 or c1 <= c0:
            continue
        rr, cc = np.mgrid[r0:r1, c0:c1]
        centres = np.column_stack([origin[0] + (cc.ravel() + 0.5) * resolution,
                                   origin[1] + (rr.ravel() + 0.5) * resolution])
        inside = points_in_poly(centres, poly).reshape(rr.shape)
        occ[r0:r1, c0:c1] &= ~inside
    if not occ.any():
        return np.zeros_like(occ)
    dist = ndimage.distance_transform_edt(~occ) * resolution
    return dist < robot_radius


class _Checker:
    def __init__(self, blocked: np.ndarray, resolution: float, origin: tuple[float, float]) -> None:
        self.blocked, self.res, self.origin = blocked, resolution, origin
        self.corridor: np.ndarray | None = None

    def free(self, xy: np.ndarray, corridor: bool = False) -> np.ndarray:
        r, c, inside = cells(xy, self.res, self.origin, self.blocked.shape)
        ok = inside.copy()
        ok[inside] = ~self.blocked[r[inside], c[inside]]
        if corridor and self.corridor is not None:
            ok[inside] &= self.corridor[r[inside], c[inside]]
        return ok

    def segment_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Exact: every cell the segment crosses is free."""
        return bool(self.free(segment_points(a, b, self.res, self.origin)).all())


def path_is_free(xy: np.ndarray, blocked: np.ndarray, resolution: float, origin: tuple[float, float]) -> bool:
    """Whether a polyline (N x 2) stays out of blocked cells (exact cell traversal)."""
    ck = _Checker(blocked, resolution, origin)
    xy = np.asarray(xy, float)
    return bool(ck.free(xy[:1]).all()) and all(ck.segment_free(a, b) for a, b in zip(xy[:-1], xy[1:]))


def _length(xy: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()) if len(xy) > 1 else 0.0


def _failed(result: PathResult, why: str) -> PathResult:
    return dataclasses.replace(result, refined=False, refine_failed=True,
                               message=(result.message + "; " if result.message else "") + f"refinement failed: {why}")


def refine_path(result: PathResult, occupancy: np.ndarray, resolution: float,
                origin: tuple[float, float], *, robot_radius: float = 0.2,
                free_footprints: Sequence[Any] = (), time_limit: float = 1.0,
                corridor: float = 1.5, tolerance: float = 0.02, seed: int | None = None) -> PathResult:
    """Smooth collision-free version of `result` (module doc); never raises on planning failure.
    With `seed` (an int >= 0) OMPL's random numbers restart from it for this call, so the same
    inputs and seed give the same path (unless `time_limit` cuts RRTConnect or the simplifier
    short); without one they differ from call to call."""
    if seed is not None and not (isinstance(seed, (int, np.integer)) and seed >= 0):
        raise PlannerInputError("seed", f"must be an int >= 0 or None, got {seed!r}")
    for name, value, least in (("resolution", resolution, 0.0), ("time_limit", time_limit, 0.0),
                               ("robot_radius", robot_radius, None), ("corridor", corridor, 0.0)):
        if not (np.isfinite(value) and (value > least if least is not None else value >= 0)):
            raise PlannerInputError(name, f"must be {'> 0' if least is not None else '>= 0'}, got {value!r}")
    if not result.reachable or len(result.waypoints) < 2:
        return result
    stop = time.monotonic() + time_limit
    wp = np.asarray(result.waypoints, float)
    if np.ptp(wp[:, 2]) > 0.5:
        return _failed(result, "the path changes floor; refine each floor's part on its own raster")
    blocked = blocked_grid(occupancy, resolution, origin, robot_radius, free_footprints)
    ck = _Checker(blocked, resolution, origin)
    xy = wp[:, :2]
    bad = np.flatnonzero(~ck.free(xy))
    if len(bad):
        return _failed(result, f"waypoint {int(bad[0])} lies in an occupied or inflated cell")
    ck.corridor = ndimage.distance_transform_edt(~_polyline_mask(xy, blocked.shape, resolution, origin)) \
        * resolution <= corridor
    from ompl import base as ob, geometric as og
    with _ompl_random(seed):
        space = ob.RealVectorStateSpace(2)
        bounds = ob.RealVectorBounds(2)
        lo, hi = xy.min(0) - corridor, xy.max(0) + corridor
        for k in range(2):
            bounds.setLow(k, float(lo[k]))
            bounds.setHigh(k, float(hi[k]))
        space.setBounds(bounds)
        si = ob.SpaceInformation(space)
        si.setStateValidityChecker(_fast_validity(~blocked & ck.corridor, resolution, origin))
        si.setStateValidityCheckingResolution(max(0.1 * resolution / space.getMaximumExtent(), 1e-5))
        si.setup()

        def state(p: np.ndarray) -> Any:
            s = space.allocState()
            s[0], s[1] = float(p[0]), float(p[1])
            return s

        pts: list[np.ndarray] = [xy[0]]
        for a, b in zip(xy[:-1], xy[1:]):
            if not ck.segment_free(a, b):
                left = stop - time.monotonic()
                if left <= 0:
                    return _failed(result, "time limit reached")
                piece = _rrt(si, state(a), state(b), left / 2)
                if piece is None:
                    return _failed(result, f"RRTConnect found no way from {a.tolist()} to {b.tolist()}")
                pts.extend(piece[1:-1])
            pts.append(b)
        path = og.PathGeometric(si)
        for p in pts:
            path.append(state(p))
        left = stop - time.monotonic()
        if left > 0:
            og.PathSimplifier(si).simplify(path, left)
    out = np.array([[path.getState(i)[0], path.getState(i)[1]] for i in range(path.getStateCount())])
    out[0], out[-1] = xy[0], xy[-1]
    coarse_len = _length(xy)
    if not path_is_free(out, blocked, resolution, origin):
        # OMPL's sampled motion checks can cut a cell corner our denser check sees: shortcut
        # the unsimplified path with our own check instead
        joined = np.array(pts)
        if not path_is_free(joined, blocked, resolution, origin):
            return _failed(result, "the replanned pieces touch a blocked cell")
        out = _shortcut(joined, ck)
    if _length(out) > coarse_len * (1 + tolerance) + ABS_TOLERANCE:
        return _failed(result, f"refined path {_length(out):.2f} m is longer than the coarse {coarse_len:.2f} m")
    waypoints = np.column_stack([out, np.full(len(out), wp[0, 2])])
    length = _length(waypoints)
    return dataclasses.replace(result, waypoints=waypoints, length=length,
                               cost=result.cost - result.length + length, refined=True, refine_failed=False)


@contextlib.contextmanager
def _ompl_random(seed: int | None) -> Iterator[None]:
    """Hold OMPL's process-wide random state for one refinement. OMPL seeds every random
    generator it creates (samplers, the simplifier's) from one global seed generator, so
    restarting that generator right before the call makes the call's draws repeat; the lock
    keeps another thread's refinement from drawing seeds in between."""
    from ompl import util as ou
    with _OMPL_LOCK:
        if seed is not None:
            ou.setLogLevel(ou.LOG_NONE)     # OMPL logs an error on reseeding after the first use
            ou.RNG.setSeed(int(seed) % 0xFFFFFFFF + 1)      # 0 is not a seed to OMPL
        ou.setLogLevel(ou.LOG_WARN)
        yield


def _fast_validity(free: np.ndarray, resolution: float, origin: tuple[float, float]) -> Any:
    """OMPL calls this per sampled state: plain Python lookups, no numpy per call."""
    rows = free.tolist()
    h, w = free.shape
    x0, y0 = float(origin[0]), float(origin[1])

    def valid(s: Any) -> bool:
        c = math.floor((s[0] - x0) / resolution)
        r = math.floor((s[1] - y0) / resolution)
        return 0 <= r < h and 0 <= c < w and rows[r][c]
    return valid


def _shortcut(xy: np.ndarray, ck: _Checker) -> np.ndarray:
    """Greedy string pulling: from each kept point jump to the farthest later point in sight.
    Never longer than the input (triangle inequality); every segment passes `ck`."""
    out, i = [xy[0]], 0
    while i < len(xy) - 1:
        j = next(j for j in range(len(xy) - 1, i, -1) if j == i + 1 or ck.segment_free(xy[i], xy[j]))
        out.append(xy[j])
        i = j
    return np.array(out)


def _rrt(si: Any, a: Any, b: Any, seconds: float) -> list[np.ndarray] | None:
    from ompl import base as ob, geometric as og
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(a, b)
    planner = og.RRTConnect(si)
    planner.setProblemDefinition(pdef)
    planner.setup()
    if not planner.solve(seconds) or not pdef.hasExactSolution():
        return None
    sol = pdef.getSolutionPath()
    return [np.array([sol.getState(i)[0], sol.getState(i)[1]]) for i in range(sol.getStateCount())]


def _polyline_mask(xy: np.ndarray, shape: tuple[int, int], resolution: float,
                   origin: tuple[float, float]) -> np.ndarray:
    """Cells the polyline passes through."""
    mask = np.zeros(shape, bool)
    for a, b in zip(xy[:-1], xy[1:]):
        r, c, ok = cells(segment_points(a, b, resolution, origin), resolution, origin, shape)
        mask[r[ok], c[ok]] = True
    return mask


def approach_goal(result: PathResult, goal: Any, occupancy: np.ndarray, resolution: float,
                  origin: tuple[float, float], *, robot_radius: float = 0.2,
                  free_footprints: Sequence[Any] = ()) -> PathResult:
    """`result` extended from its last waypoint straight towards the point `goal` (x, y, ...)
    as far as the robot fits (the cells `blocked_grid` leaves free): a graph path ends at the
    waypoint nearest the goal, which may lie metres from it (a desk against a wall is seen from
    the middle of the room); the robot's last leg goes up to the goal or to what stands there."""
    if not result.reachable or not len(result.waypoints):
        return result
    end = np.asarray(result.waypoints[-1], float)
    target = np.asarray(goal, float).reshape(-1)[:2]
    blocked = blocked_grid(occupancy, resolution, origin, robot_radius, free_footprints)
    ck = _Checker(blocked, resolution, origin)
    if not np.linalg.norm(target - end[:2]):
        return result
    pts = _half_cell_samples(end[:2], target, resolution)
    reach = _last_free(ck.free(pts))
    if reach < 1 or not ck.segment_free(pts[0], pts[reach]):
        return result
    last = np.array([*pts[reach], end[2]])
    step = float(np.linalg.norm(last[:2] - end[:2]))
    return dataclasses.replace(result, waypoints=np.vstack([result.waypoints, last]),
                               length=result.length + step, cost=result.cost + step)


def _half_cell_samples(a: np.ndarray, b: np.ndarray, resolution: float) -> np.ndarray:
    """Points from `a` to `b` (both included) every half cell or less."""
    n = max(1, int(np.ceil(np.linalg.norm(b - a) / (resolution / 2))))
    return a + np.linspace(0.0, 1.0, n + 1)[:, None] * (b - a)


def _last_free(free: np.ndarray) -> int:
    """Index of the last sample before the first blocked one (-1: the first is blocked)."""
    return len(free) - 1 if free.all() else int(np.argmin(free)) - 1


def _link_checker(graph: Any, occupancy: np.ndarray, resolution: float,
                  origin: tuple[float, float], robot_radius: float,
                  footprints: dict[int, Any] | None) -> Callable[[int, np.ndarray], np.ndarray]:
    """free(row, points): which points of a straight link to node `row` the robot may stand
    on: cells `blocked_grid` leaves free, or, for an interactive node, the box around its
    object's footprint in `footprints` (object id -> K x 2 corner points) grown by the robot
    radius (the robot may cross it once the object is moved)."""
    ck = _Checker(blocked_grid(occupancy, resolution, origin, robot_radius), resolution, origin)
    boxes = {int(k): np.asarray(v, float).reshape(-1, 2) for k, v in (footprints or {}).items()}

    def free(row: int, pts: np.ndarray) -> np.ndarray:
        ok = ck.free(pts)
        if graph.kind[row] == "interactive" and int(graph.object_id[row]) in boxes:
            lo, hi = _grown_box(boxes[int(graph.object_id[row])], robot_radius)
            ok |= np.all((pts >= lo) & (pts <= hi), axis=1)
        return ok
    return free


def _rows_near(graph: Any, point: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
    d = np.hypot(graph.xyz[:, 0] - point[0], graph.xyz[:, 1] - point[1])
    rows = np.flatnonzero((graph.floor == graph.floor_of_point(point)) & (d <= reach))
    return rows, d


def start_links(graph: Any, start: Any, occupancy: np.ndarray, resolution: float,
                origin: tuple[float, float], *, robot_radius: float = 0.2, reach: float = 3.0,
                footprints: dict[int, Any] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(rows, distances) of the nodes of `graph` on the start's floor within `reach` metres
    that the robot at `start` reaches in a straight line: every sample of the segment, the
    start included (a robot already touching an obstacle links nowhere: its way out is the
    graph's), is free by `_link_checker`. The caller chooses what `occupancy` calls occupied
    (e.g. unknown cells free: a scan gap next to where the robot stands)."""
    p = np.asarray(start, float).reshape(-1)
    rows, d = _rows_near(graph, p, reach)
    free = _link_checker(graph, occupancy, resolution, origin, robot_radius, footprints)
    ok = np.array([bool(free(i, segment_points(p[:2], graph.xyz[i, :2], resolution,
                                               origin)).all()) for i in rows.tolist()], bool)
    return rows[ok], d[rows[ok]]


def raster_start_links(graph: Any, start: Any, occupancy: np.ndarray, resolution: float,
                       origin: tuple[float, float], *, robot_radius: float = 0.2,
                       reach: float = 3.0, snap: float = 0.5,
                       footprints: dict[int, Any] | None = None
                       ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], float]:
    """(rows, lengths, legs, step) of the nodes of `graph` on the start's floor that the robot
    at `start` reaches along the free cells of `blocked_grid` within `reach` metres of path
    (not only in a straight line: a start between a bed and a nightstand must first go round
    one). Free nodes are reached over free cells; an interactive node whose object is in
    `footprints` (object id -> corner points) also over the box round that footprint grown by
    the robot radius, as `start_links` allows, on the leg to that node only (an obstacle in a
    door, reached from the room beside it). A start in blocked cells (against an obstacle,
    inside its robot-radius margin) first steps straight to the nearest free cell centre
    within `snap` metres, crossing no occupied cell; with none there it links nowhere. Each
    leg is the polyline from `start` (its first point) to the node, string-pulled, every
    segment free but the step out; `lengths` are the legs' lengths, `step` the length of the
    step out (0: none)."""
    p = np.asarray(start, float).reshape(-1)
    occ = np.asarray(occupancy) != 0
    blocked = blocked_grid(occ, resolution, origin, robot_radius)
    exit_ = _free_exit(p[:2], occ, blocked, resolution, origin, snap)
    if exit_ is None:
        return np.zeros(0, np.int64), np.zeros(0), [], 0.0
    step = float(np.linalg.norm(exit_ - p[:2]))
    rows, _ = _rows_near(graph, p, reach + snap)
    groups = [(blocked, rows[graph.kind[rows] == "free"])]
    for oid, corners in (footprints or {}).items():
        mine = rows[(graph.kind[rows] == "interactive") & (graph.object_id[rows] == int(oid))]
        if len(mine):
            groups.append((blocked & ~_box_mask(corners, robot_radius, blocked.shape, resolution,
                                                origin), mine))
    keep, lengths, legs = [], [], []
    for grid, group in groups:
        for i, xy in _raster_legs(graph, group, exit_, grid, resolution, origin, reach):
            leg = np.vstack([p[:2], xy]) if step > 0 else xy
            keep.append(i)
            lengths.append(_length(leg))
            legs.append(leg)
    return np.asarray(keep, np.int64), np.asarray(lengths, float), legs, step


def _box_mask(corners: Any, margin: float, shape: tuple[int, int], resolution: float,
              origin: tuple[float, float]) -> np.ndarray:
    """Cells whose centre lies in the axis-aligned box round `corners` grown by `margin`."""
    lo, hi = _grown_box(corners, margin)
    xs = origin[0] + (np.arange(shape[1]) + 0.5) * resolution
    ys = origin[1] + (np.arange(shape[0]) + 0.5) * resolution
    return ((ys >= lo[1]) & (ys <= hi[1]))[:, None] & ((xs >= lo[0]) & (xs <= hi[0]))[None, :]


def _grown_box(corners: Any, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) corners of the axis-aligned box round `corners` (K x 2) grown by `margin`:
    where a robot may stand once the object is moved."""
    pts = np.asarray(corners, float).reshape(-1, 2)
    return pts.min(0) - margin, pts.max(0) + margin


def _raster_legs(graph: Any, rows: np.ndarray, exit_: np.ndarray, blocked: np.ndarray,
                 resolution: float, origin: tuple[float, float], reach: float
                 ) -> list[tuple[int, np.ndarray]]:
    """(row, string-pulled polyline from `exit_`) for each node of `rows` that a path over the
    free cells of `blocked` reaches within `reach` metres of `exit_` (the string-pulled
    polyline's length, not the grid geodesic's, which is up to GRID_DETOUR times longer)."""
    if not len(rows):
        return []
    ck = _Checker(blocked, resolution, origin)
    # the search window: every cell within `reach` of the exit
    h, w = blocked.shape
    [r], [c], _ = cells(exit_, resolution, origin, blocked.shape)
    span = int(np.ceil(reach / resolution)) + 1
    r0, c0, r1, c1 = max(r - span, 0), max(c - span, 0), min(r + span + 1, h), min(c + span + 1, w)
    # 4-connected: consecutive cells share a side, so string pulling keeps every segment free
    # (a diagonal step may cut the corner of a blocked cell)
    mcp = MCP_Geometric(np.where(blocked[r0:r1, c0:c1], np.inf, 1.0), fully_connected=False)
    cost, _ = mcp.find_costs([(r - r0, c - c0)])
    node_r, node_c, _ = cells(graph.xyz[rows, :2], resolution, origin, blocked.shape)
    out = []
    for i, nr, nc in zip(rows.tolist(), node_r.tolist(), node_c.tolist()):
        if not (r0 <= nr < r1 and c0 <= nc < c1) or \
                cost[nr - r0, nc - c0] * resolution > reach * GRID_DETOUR:
            continue
        trace = np.array(mcp.traceback((nr - r0, nc - c0)), float) + (r0, c0)
        xy = np.column_stack([origin[0] + (trace[:, 1] + 0.5) * resolution,
                              origin[1] + (trace[:, 0] + 0.5) * resolution])
        xy[0], xy[-1] = exit_, graph.xyz[i, :2]
        xy = _shortcut(xy, ck)
        if _length(xy) <= reach:        # the string-pulled leg counts, not the grid's
            out.append((i, xy))
    return out


def _free_exit(p: np.ndarray, occ: np.ndarray, blocked: np.ndarray, resolution: float,
               origin: tuple[float, float], snap: float) -> np.ndarray | None:
    """`p` if its cell is free, else the nearest free cell centre within `snap` metres whose
    straight step from `p` crosses no occupied cell (None: no such cell)."""
    [r], [c], [inside] = cells(p, resolution, origin, blocked.shape)
    h, w = blocked.shape
    if not inside or occ[r, c]:
        return None
    if not blocked[r, c]:
        return p
    span = int(np.ceil(snap / resolution)) + 1
    rr, cc = np.mgrid[max(r - span, 0):min(r + span + 1, h), max(c - span, 0):min(c + span + 1, w)]
    centres = np.column_stack([origin[0] + (cc.ravel() + 0.5) * resolution,
                               origin[1] + (rr.ravel() + 0.5) * resolution])
    d = np.linalg.norm(centres - p, axis=1)
    for k in np.argsort(d):
        if d[k] > snap:
            break
        if blocked[rr.ravel()[k], cc.ravel()[k]]:
            continue
        sr, sc, inside = cells(segment_points(p, centres[k], resolution, origin), resolution,
                               origin, occ.shape)
        if inside.all() and not occ[sr, sc].any():
            return centres[k]
    return None


def goal_links(graph: Any, goal: Any, occupancy: np.ndarray, resolution: float,
               origin: tuple[float, float], *, robot_radius: float = 0.2, reach: float = 3.0,
               within: float = 1.0, footprints: dict[int, Any] | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, leg lengths, leg ends (M x 2)) of the nodes within `reach` metres of the point
    `goal` from which a straight leg towards it, as far as the robot fits (`_link_checker`),
    ends within `within` metres of it: the graph path may end at any of them and walk that leg
    (`approach_goal` from every node at once)."""
    q = np.asarray(goal, float).reshape(-1)
    rows, _ = _rows_near(graph, q, reach)
    q = q[:2]
    free = _link_checker(graph, occupancy, resolution, origin, robot_radius, footprints)
    keep, legs, ends = [], [], []
    for i in rows.tolist():
        a = graph.xyz[i, :2]
        pts = _half_cell_samples(a, q, resolution)
        last = _last_free(free(i, pts))
        if last >= 0 and np.linalg.norm(pts[last] - q) <= within:
            keep.append(i)
            legs.append(float(np.linalg.norm(pts[last] - a)))
            ends.append(pts[last])
    return (np.asarray(keep, np.int64), np.asarray(legs, float),
            np.asarray(ends, float).reshape(-1, 2))
