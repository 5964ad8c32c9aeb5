"""Navigation tasks on a procedural house: "Find the X in the Y" from several start points.

A target is a piece of furniture whose (label, room type) pair is unique in the house, so the
instruction names exactly one object. Start points are free cells (agent radius, obstacles in
place) in rooms other than the target's, drawn with a seeded generator. The reference ("oracle")
path length for SPL is the geodesic in the ground-truth free space with every movable obstacle
moved away, to the nearest cell within the success radius of the target.

As in the paper, most tasks are chosen to need an interaction: a task is `blocked` when no path
exists with the obstacles in place, `shortcut` when moving them saves more than SHORTCUT metres,
else `open`; blocked and shortcut tasks are taken first."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from skimage.graph import MCP_Geometric

from ingest.sources.synthetic import free_space
from ingest.sources.synthetic.model import Furniture, House, Obstacle

SUCCESS_RADIUS = 1.5
SHORTCUT = 1.0
CANDIDATES_PER_TASK = 4


@dataclass
class Task:
    house_seed: int
    index: int
    instruction: str
    target: Furniture
    room_type: str
    start: tuple[float, float, float]    # x, y, z (floor height)
    floor: int
    oracle_length: float                 # geodesic with all movable obstacles moved (inf: none)
    static_length: float                 # geodesic with the obstacles in place (inf: none)

    @property
    def kind(self) -> str:
        if not np.isfinite(self.static_length):
            return "blocked"
        return "shortcut" if self.static_length - self.oracle_length > SHORTCUT else "open"


def box_distance(x: float, y: float, obj: Furniture) -> float:
    """2-D distance from (x, y) to the object's footprint (0 inside)."""
    dx = max(obj.bbox_min[0] - x, 0.0, x - obj.bbox_max[0])
    dy = max(obj.bbox_min[1] - y, 0.0, y - obj.bbox_max[1])
    return float(np.hypot(dx, dy))


def targets(house: House) -> list[tuple[Furniture, str]]:
    """Furniture whose (label, room type) is unique in the house, with that room type."""
    pairs: dict[tuple[str, str], list[Furniture]] = {}
    for o in house.objects:
        if isinstance(o, Obstacle):
            continue
        pairs.setdefault((o.label, house.room(o.room_id).type), []).append(o)
    return [(objs[0], rt) for (label, rt), objs in sorted(pairs.items()) if len(objs) == 1]


def oracle_length(house: House, floor: int, start_xy: tuple[float, float], target: Furniture,
                  moved: str = "all") -> float:
    space = free_space(house, floor, moved)
    r, c = space.cell(*start_xy)
    if not space.is_free(*start_xy):
        return float("inf")
    cost = np.where(space.mask, 1.0, np.inf)
    mcp = MCP_Geometric(cost)
    dist, _ = mcp.find_costs([(r, c)])
    rows, cols = np.nonzero(np.isfinite(dist))
    if rows.size == 0:
        return float("inf")
    xs = space.origin[0] + (cols + 0.5) * space.resolution
    ys = space.origin[1] + (rows + 0.5) * space.resolution
    dx = np.maximum.reduce([target.bbox_min[0] - xs, np.zeros_like(xs), xs - target.bbox_max[0]])
    dy = np.maximum.reduce([target.bbox_min[1] - ys, np.zeros_like(ys), ys - target.bbox_max[1]])
    near = np.hypot(dx, dy) <= SUCCESS_RADIUS
    if not near.any():
        return float("inf")
    return float(dist[rows[near], cols[near]].min() * space.resolution)


def make_tasks(house: House, n_tasks: int, seed: int, starts_per_target: int = 3) -> list[Task]:
    """Up to `n_tasks` tasks: targets in a seeded order, each from up to `starts_per_target`
    start points in other rooms; tasks no agent could solve are dropped, and blocked or
    shortcut tasks come before open ones."""
    rng = np.random.default_rng([seed, house.seed])
    pool = targets(house)
    spaces = {f.level: free_space(house, f.level, ()) for f in house.floors}
    found: list[Task] = []
    for ti in rng.permutation(len(pool)):
        target, room_type = pool[ti]
        floor = target.floor
        others = [r for r in house.rooms_on(floor) if r.id != target.room_id]
        for _ in range(starts_per_target if others else 0):
            start = _free_point(spaces[floor], others[rng.integers(len(others))].bounds, rng)
            if start is None:
                continue
            length = oracle_length(house, floor, start, target)
            if np.isfinite(length):
                found.append(Task(house.seed, 0, f"Find the {target.label} in the {room_type}",
                                  target, room_type, (start[0], start[1], house.floors[floor].z),
                                  floor, length, oracle_length(house, floor, start, target, "none")))
        if len(found) >= CANDIDATES_PER_TASK * n_tasks:
            break
    chosen = sorted(found, key=lambda t: t.kind == "open")[:n_tasks]   # stable: seeded order
    for i, t in enumerate(chosen):
        t.index = i
    return chosen


def _free_point(space, bounds, rng: np.random.Generator) -> tuple[float, float] | None:
    x0, y0, x1, y1 = bounds
    for _ in range(200):
        x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
        if space.is_free(x, y):
            return float(x), float(y)
    return None
