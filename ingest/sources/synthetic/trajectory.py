"""A scan trajectory as in the paper: camera 1.5 m above the floor, looking level, moving 0.2 m
per step and turning 5 degrees per turn step. It visits every room (the most open spot near the
room's centre), turns a full circle there, walks between rooms along shortest free-space paths
through the doorways (fixed objects are avoided; movable obstacles are low enough for the camera
to pass over them, which a path does only where the detour would be over 6 m longer) and
climbs the stairs to the next floor.

Poses are 4x4 camera-to-world matrices of an OpenCV camera (x right, y down, z forward) in the
z-up world of `ingest/sources/base.py`.
"""
from __future__ import annotations

import math

import numpy as np
from scipy import ndimage
from skimage.graph import MCP_Geometric

from .ground_truth import AGENT_RADIUS, FreeSpace, free_space
from .model import House
from .raster import Grid

CAMERA_HEIGHT = 1.5
STEP = 0.2
TURN_DEG = 5.0
CLEARANCE = AGENT_RADIUS            # the generator guarantees this clearance through every doorway


def camera_pose(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    """Camera at (x, y, z) looking level along heading `yaw` (radians from +x)."""
    c, s = math.cos(yaw), math.sin(yaw)
    pose = np.eye(4)
    pose[:3, 0] = (s, -c, 0.0)     # image right
    pose[:3, 1] = (0.0, 0.0, -1.0)  # image down
    pose[:3, 2] = (c, s, 0.0)      # viewing direction
    pose[:3, 3] = (x, y, z)
    return pose


def _turns(yaw0: float, yaw1: float, turn: float) -> list[float]:
    """Headings from yaw0 (exclusive) to yaw1 (inclusive) in steps of at most `turn`."""
    d = (yaw1 - yaw0 + math.pi) % (2 * math.pi) - math.pi
    n = int(math.ceil(abs(d) / turn - 1e-9))
    return [yaw0 + d * (k + 1) / n for k in range(n)]


class _Walker:
    def __init__(self, step: float, turn: float) -> None:
        self.step, self.turn = step, turn
        self.poses: list[np.ndarray] = []
        self.x = self.y = self.z = self.yaw = 0.0

    def put(self, x: float, y: float, z: float, yaw: float) -> None:
        self.x, self.y, self.z, self.yaw = x, y, z, yaw
        self.poses.append(camera_pose(x, y, z, yaw))

    def face(self, yaw: float) -> None:
        for a in _turns(self.yaw, yaw, self.turn):
            self.put(self.x, self.y, self.z, a)

    def spin(self) -> None:
        n = int(round(360 / math.degrees(self.turn)))
        yaw0 = self.yaw
        for k in range(1, n + 1):
            self.put(self.x, self.y, self.z, yaw0 + 2 * math.pi * k / n)

    def walk(self, points: list[tuple[float, float, float]]) -> None:
        """Along a polyline: turn to face each segment, then step along it."""
        for px, py, pz in points:
            dx, dy = px - self.x, py - self.y
            length = math.hypot(dx, dy)
            if length < 1e-6:
                continue
            self.face(math.atan2(dy, dx))
            n = max(1, int(math.ceil(length / self.step - 1e-9)))
            x0, y0, z0 = self.x, self.y, self.z
            for k in range(1, n + 1):
                f = k / n
                self.put(x0 + dx * f, y0 + dy * f, z0 + (pz - z0) * f, self.yaw)


def _visit_point(space: FreeSpace, bounds, labels: np.ndarray, main: int) -> tuple[float, float] | None:
    """The most open free cell of a room, preferring its centre."""
    g = Grid(space.origin, space.resolution, space.mask.shape)
    rows, cols = g.span(bounds)
    free = space.mask[rows, cols] & (labels[rows, cols] == main)
    if not free.any():
        return None
    edt = ndimage.distance_transform_edt(free) * space.resolution
    rr, cc = np.mgrid[0:free.shape[0], 0:free.shape[1]]
    cr, ccen = (free.shape[0] - 1) / 2, (free.shape[1] - 1) / 2
    score = np.minimum(edt, 1.0) - 0.25 * np.hypot(rr - cr, cc - ccen) * space.resolution
    score[~free] = -np.inf
    r, c = np.unravel_index(int(np.argmax(score)), free.shape)
    return g.centre(rows.start + r, cols.start + c)


def _visible(mask: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    n = int(np.ceil(np.abs(b - a).max() * 5)) + 1
    pts = np.rint(a + (b - a) * np.linspace(0, 1, n)[:, None]).astype(int)
    return bool(mask[pts[:, 0], pts[:, 1]].all())


def _path(mcp: MCP_Geometric, space: FreeSpace, goal: tuple[float, float]) -> list[tuple[float, float]]:
    """Shortest grid path to `goal`, straightened: each vertex jumps to the farthest later cell
    it sees in a straight line through free cells."""
    cells = np.array(mcp.traceback(space.cell(*goal)), float)
    keep, i = [], 0
    while i < len(cells) - 1:
        j = i + 1
        while j + 1 < len(cells) and _visible(space.mask, cells[i], cells[j + 1]):
            j += 1
        keep.append(cells[j])
        i = j
    return [(space.origin[0] + (c + 0.5) * space.resolution, space.origin[1] + (r + 0.5) * space.resolution)
            for r, c in keep[:-1]] + [goal]


def scan_trajectory(house: House, *, step: float = STEP, turn_deg: float = TURN_DEG,
                    height: float = CAMERA_HEIGHT, stride: int = 1) -> np.ndarray:
    """(N, 4, 4) camera-to-world poses covering every room of every floor; `stride` keeps every
    stride-th pose (the first and last always kept)."""
    walker = _Walker(step, math.radians(turn_deg))
    start: tuple[float, float] | None = None
    for fl in house.floors:
        space = free_space(house, fl.level, "all", radius=CLEARANCE)
        labels, _ = ndimage.label(space.mask)
        z = fl.z + height
        up = next((s for s in house.stairs if s.floor_from == fl.level), None)
        if start is None:
            first = house.rooms_on(fl.level)[0]
            big = np.bincount(labels.ravel())[1:].argmax() + 1
            start = _visit_point(space, first.bounds, labels, big)
            walker.put(start[0], start[1], z, 0.0)
        main = labels[space.cell(walker.x, walker.y)]
        targets = {}
        for r in house.rooms_on(fl.level):
            p = _visit_point(space, r.bounds, labels, main)
            if p is not None:
                targets[r.id] = p
        # passing over a movable obstacle costs as much as a 6 m detour
        blocked_as_is = ~free_space(house, fl.level, "none", radius=CLEARANCE).mask
        cost = np.where(space.mask, np.where(blocked_as_is, 6.0 / space.resolution, 1.0), np.inf)
        while targets:
            mcp = MCP_Geometric(cost)
            dist, _ = mcp.find_costs([space.cell(walker.x, walker.y)])
            rid = min(targets, key=lambda k: (dist[space.cell(*targets[k])], k))
            goal = targets.pop(rid)
            walker.walk([(x, y, z) for x, y in _path(mcp, space, goal)])
            walker.spin()
        if up is not None:
            mcp = MCP_Geometric(cost)
            mcp.find_costs([space.cell(walker.x, walker.y)])
            walker.walk([(x, y, z) for x, y in _path(mcp, space, up.bottom[:2])])
            x0, y0, x1, y1 = up.footprint
            ym = (y0 + y1) / 2
            top_z = house.floors[up.floor_to].z + height
            walker.walk([(x0, ym, z), (x1, ym, top_z), (up.top[0], up.top[1], top_z)])
    poses = np.stack(walker.poses)
    if stride > 1:
        keep = sorted(set(range(0, len(poses), stride)) | {len(poses) - 1})
        poses = poses[keep]
    return poses
