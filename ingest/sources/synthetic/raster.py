"""Top-down rasters of house geometry.

Convention (as planner/voronoi.py): cell (r, c) has its centre at
x = origin_x + (c + 0.5) * res, y = origin_y + (r + 0.5) * res. A box marks every cell it
overlaps (conservative, so a 5 cm screen or a 10 cm wall never leaves a hole); a sphere marks
the cells whose centres lie within its radius plus half a cell.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from scipy import ndimage

from .model import Furniture, Rect


@dataclass(frozen=True)
class Grid:
    origin: tuple[float, float]
    res: float
    shape: tuple[int, int]       # rows (y), cols (x)

    @classmethod
    def covering(cls, rect: Rect, res: float, margin: float = 0.0) -> "Grid":
        x0, y0, x1, y1 = rect
        ox, oy = x0 - margin, y0 - margin
        return cls((ox, oy), res, (math.ceil(round((y1 + margin - oy) / res, 6)),
                                   math.ceil(round((x1 + margin - ox) / res, 6))))

    def cell(self, x: float, y: float) -> tuple[int, int]:
        return (int(math.floor((y - self.origin[1]) / self.res)),
                int(math.floor((x - self.origin[0]) / self.res)))

    def centre(self, r: int, c: int) -> tuple[float, float]:
        return (self.origin[0] + (c + 0.5) * self.res, self.origin[1] + (r + 0.5) * self.res)

    def span(self, rect: Rect) -> tuple[slice, slice]:
        """Rows and columns of the cells a rectangle overlaps (clipped to the grid)."""
        x0, y0, x1, y1 = rect
        ox, oy = self.origin
        c0 = max(0, math.floor(round((x0 - ox) / self.res, 6)))
        c1 = min(self.shape[1], math.ceil(round((x1 - ox) / self.res, 6)))
        r0 = max(0, math.floor(round((y0 - oy) / self.res, 6)))
        r1 = min(self.shape[0], math.ceil(round((y1 - oy) / self.res, 6)))
        return slice(r0, max(r0, r1)), slice(c0, max(c0, c1))

    def fill(self, mask: np.ndarray, rect: Rect, value: bool = True) -> None:
        mask[self.span(rect)] = value

    def fill_object(self, mask: np.ndarray, obj: Furniture) -> None:
        rect = (obj.bbox_min[0], obj.bbox_min[1], obj.bbox_max[0], obj.bbox_max[1])
        if obj.shape != "sphere":
            self.fill(mask, rect)
            return
        rows, cols = self.span(rect)
        cx, cy = (rect[0] + rect[2]) / 2, (rect[1] + rect[3]) / 2
        radius = (rect[2] - rect[0]) / 2 + self.res / 2
        r = np.arange(rows.start, rows.stop)[:, None]
        c = np.arange(cols.start, cols.stop)[None, :]
        xs, ys = self.origin[0] + (c + 0.5) * self.res, self.origin[1] + (r + 0.5) * self.res
        mask[rows, cols] |= (xs - cx) ** 2 + (ys - cy) ** 2 <= radius ** 2


def clearance_mask(free: np.ndarray, res: float, radius: float) -> np.ndarray:
    """Cells whose centre is more than `radius` from every blocked cell: where a disc-shaped
    agent of that radius can stand."""
    if radius <= 0:
        return free.copy()
    return ndimage.distance_transform_edt(free) * res > radius
