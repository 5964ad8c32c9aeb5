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

import dataclasses
from dataclasses import dataclass

import numpy as np
from skimage.graph import MCP_Geometric

from ingest.sources.synthetic import free_space
from ingest.sources.synthetic.ground_truth import FreeSpace, grid, occupied, walkable
from ingest.sources.synthetic.raster import clearance_mask
from ingest.sources.synthetic.model import Furniture, House, Obstacle
from planner.metrics import SUCCESS_RADIUS

SHORTCUT = 1.0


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
    lookalike_length: float = float("inf")   # geodesic with the look-alikes moved too

    @property
    def lookalike(self) -> bool:
        return self.oracle_length - self.lookalike_length > SHORTCUT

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


def centre_distance(x: float, y: float, obj: Furniture) -> float:
    """2-D distance from (x, y) to the object's centre (the paper's success measure)."""
    return float(np.hypot(x - obj.centroid[0], y - obj.centroid[1]))


def without_lookalikes(house: House, floor: int) -> FreeSpace:
    """The free space with every obstacle gone, the fixed look-alikes too (what a verifier that
    judged them movable would believe)."""
    space = free_space(house, floor, "all")
    g = grid(house, space.resolution)
    look = np.zeros(g.shape, bool)
    for o in house.obstacles:
        if o.floor == floor and not o.movable:
            g.fill_object(look, o)
    occ = occupied(house, floor, "all", space.resolution) & ~look
    mask = clearance_mask(walkable(house, floor, space.resolution) & ~occ, space.resolution,
                          space.radius)
    return dataclasses.replace(space, mask=mask)


def oracle_length(house: House, floor: int, start_xy: tuple[float, float], target: Furniture,
                  moved: str | list[int] | FreeSpace = "all") -> float:
    """Geodesic from the start to within the success radius of the target's centre, with the
    obstacles in `moved` away (or in the given free space)."""
    space = moved if isinstance(moved, FreeSpace) else free_space(house, floor, moved)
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
    near = np.hypot(xs - target.centroid[0], ys - target.centroid[1]) <= SUCCESS_RADIUS
    if not near.any():
        return float("inf")
    return float(dist[rows[near], cols[near]].min() * space.resolution)


def make_tasks(house: House, n_tasks: int, seed: int, starts_per_target: int = 3) -> list[Task]:
    """The first `n_tasks` tasks in seeded order: targets in a seeded permutation, each from up
    to `starts_per_target` start points in other rooms; tasks no agent could solve are dropped,
    none is preferred for what it needs."""
    rng = np.random.default_rng([seed, house.seed])
    pool = targets(house)
    spaces = {f.level: free_space(house, f.level, ()) for f in house.floors}
    look = {f.level: without_lookalikes(house, f.level) for f in house.floors}
    found: list[Task] = []
    for ti in rng.permutation(len(pool)):
        target, room_type = pool[ti]
        floor = target.floor
        others = [r for r in house.rooms_on(floor) if r.id != target.room_id]
        for _ in range(starts_per_target if others else 0):
            if len(found) == n_tasks:
                return found
            start = _free_point(spaces[floor], others[rng.integers(len(others))].bounds, rng)
            if start is None:
                continue
            length = oracle_length(house, floor, start, target)
            if np.isfinite(length):
                found.append(Task(house.seed, len(found),
                                  f"Find the {target.label} in the {room_type}", target,
                                  room_type, (start[0], start[1], house.floors[floor].z), floor,
                                  length, oracle_length(house, floor, start, target, "none"),
                                  oracle_length(house, floor, start, target, look[floor])))
    return found


def _free_point(space, bounds, rng: np.random.Generator) -> tuple[float, float] | None:
    x0, y0, x1, y1 = bounds
    for _ in range(200):
        x, y = rng.uniform(x0, x1), rng.uniform(y0, y1)
        if space.is_free(x, y):
            return float(x), float(y)
    return None
