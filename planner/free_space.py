"""A floor's occupancy raster from what a place graph asserts (Hydra's places: each one is the
centre of an obstacle-free sphere whose radius is its distance to the nearest obstacle), and
from a mesh's vertices where there is one.

Free: the disc of each place's radius, the corridor of each place edge (the segment, widened
by the smaller radius of its ends: neighbouring places' spheres overlap along it), and the
cells holding floor-level vertices. Occupied: the footprints of the objects and the cells
holding vertices at obstacle height. Unknown: everything else (the planner treats it as
blocked). Navigable: free cells at least `robot_radius` from every non-free cell."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from planner.errors import PlannerInputError

MAX_CELLS = 4_000_000           # a coarser grid beyond this many cells
FREE, OCCUPIED, UNKNOWN = 0, 1, 255


@dataclass
class FreeSpace:
    resolution: float
    origin: tuple[float, float]          # world (x, y) of cell (0, 0)'s corner
    occupancy: np.ndarray                # H x W uint8: 0 free, 1 occupied, 255 unknown
    navigable: np.ndarray                # H x W bool


def free_space_raster(centres: np.ndarray, radii: np.ndarray, edges: np.ndarray,
                      boxes: np.ndarray, *, floor_points: np.ndarray | None = None,
                      obstacle_points: np.ndarray | None = None, resolution: float = 0.05,
                      robot_radius: float = 0.2) -> FreeSpace:
    """centres: P x 2 place positions (x, y); radii: P free radii (> 0); edges: E x 2 index
    pairs into centres; boxes: B x 4 object footprints (x0, y0, x1, y1); floor_points and
    obstacle_points: K x 2 vertex positions at floor level and at obstacle height."""
    centres = np.asarray(centres, np.float64).reshape(-1, 2)
    radii = np.asarray(radii, np.float64).reshape(-1)
    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    floor = np.asarray(floor_points if floor_points is not None else [], np.float64).reshape(-1, 2)
    walls = np.asarray(obstacle_points if obstacle_points is not None else [],
                       np.float64).reshape(-1, 2)
    if len(radii) != len(centres) or not np.all(radii > 0):
        raise PlannerInputError("radii", "every place needs a positive free radius")
    if not len(centres) and not len(floor):
        raise PlannerInputError("centres", "no places and no floor points: nothing is free")
    extent = [centres - radii[:, None], centres + radii[:, None], boxes[:, :2], boxes[:, 2:],
              floor, walls]
    lo = np.min([e.min(0) for e in extent if len(e)], axis=0) - resolution
    hi = np.max([e.max(0) for e in extent if len(e)], axis=0) + resolution
    resolution = max(resolution, float(np.sqrt(np.prod(hi - lo) / MAX_CELLS)))
    w, h = (np.ceil((hi - lo) / resolution).astype(int))
    ys, xs = (lo[1] + (np.arange(h) + 0.5) * resolution, lo[0] + (np.arange(w) + 0.5) *
              resolution)
    free = np.zeros((h, w), bool)
    for c, r in zip(centres, radii):
        _mark_segment(free, xs, ys, c, c, r, lo, resolution)
    for i, j in edges:
        _mark_segment(free, xs, ys, centres[i], centres[j], min(radii[i], radii[j]), lo,
                      resolution)
    free[_cells(floor, lo, resolution, free.shape)] = True
    occupancy = np.where(free, FREE, UNKNOWN).astype(np.uint8)
    occupancy[_cells(walls, lo, resolution, free.shape)] = OCCUPIED
    for x0, y0, x1, y1 in boxes:
        c0, r0 = np.floor((np.array([x0, y0]) - lo) / resolution).astype(int)
        c1, r1 = np.ceil((np.array([x1, y1]) - lo) / resolution).astype(int)
        occupancy[max(r0, 0):max(r1, r0 + 1), max(c0, 0):max(c1, c0 + 1)] = OCCUPIED
    grow = max(1, int(round(robot_radius / resolution)))
    disk = np.hypot(*np.mgrid[-grow:grow + 1, -grow:grow + 1]) <= grow
    navigable = (occupancy == FREE) & ~ndimage.binary_dilation(occupancy != FREE, disk)
    return FreeSpace(resolution, (float(lo[0]), float(lo[1])), occupancy, navigable)


def _cells(xy: np.ndarray, lo: np.ndarray, resolution: float, shape: tuple[int, int]
           ) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the cells holding the points (inside the grid)."""
    c, r = np.floor((xy - lo) / resolution).astype(int).T
    keep = (r >= 0) & (r < shape[0]) & (c >= 0) & (c < shape[1])
    return r[keep], c[keep]


def _mark_segment(free: np.ndarray, xs: np.ndarray, ys: np.ndarray, a: np.ndarray,
                  b: np.ndarray, radius: float, lo: np.ndarray, resolution: float) -> None:
    """Set the cells whose centres lie within `radius` of segment a-b."""
    c0, r0 = np.floor((np.minimum(a, b) - radius - lo) / resolution).astype(int)
    c1, r1 = np.ceil((np.maximum(a, b) + radius - lo) / resolution).astype(int) + 1
    r0, c0 = max(r0, 0), max(c0, 0)
    px, py = np.meshgrid(xs[c0:c1], ys[r0:r1])
    d = b - a
    t = np.clip(((px - a[0]) * d[0] + (py - a[1]) * d[1]) / max(float(d @ d), 1e-12), 0, 1)
    near = np.hypot(px - a[0] - t * d[0], py - a[1] - t * d[1]) <= radius
    free[r0:r0 + near.shape[0], c0:c0 + near.shape[1]] |= near
