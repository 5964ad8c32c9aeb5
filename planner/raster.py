"""Raster helpers under the shared convention: cell (r, c) of a grid with `resolution` and
`origin = (x0, y0)` covers x in [x0 + c res, x0 + (c + 1) res), y in [y0 + r res, y0 + (r + 1) res)."""
from __future__ import annotations

import numpy as np


def cells(xy: np.ndarray, resolution: float, origin: tuple[float, float],
          shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, inside) of world points (M x 2)."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    c = np.floor((xy[:, 0] - origin[0]) / resolution).astype(int)
    r = np.floor((xy[:, 1] - origin[1]) / resolution).astype(int)
    inside = (r >= 0) & (r < shape[0]) & (c >= 0) & (c < shape[1])
    return r, c, inside


def segment_points(a: np.ndarray, b: np.ndarray, resolution: float,
                   origin: tuple[float, float]) -> np.ndarray:
    """One point inside every cell the segment a-b passes through (exact: the segment is cut
    where it crosses grid lines and each piece's midpoint is taken), plus both ends."""
    a, b = np.asarray(a, float)[:2], np.asarray(b, float)[:2]
    d = b - a
    ts = [np.array([0.0, 1.0])]
    for k in range(2):
        if d[k] != 0:
            lo, hi = sorted((a[k], b[k]))
            lines = origin[k] + resolution * np.arange(np.ceil((lo - origin[k]) / resolution),
                                                       np.floor((hi - origin[k]) / resolution) + 1)
            ts.append((lines - a[k]) / d[k])
    t = np.unique(np.clip(np.concatenate(ts), 0.0, 1.0))
    mids = (t[:-1] + t[1:]) / 2 if len(t) > 1 else t
    return a + np.concatenate([[0.0], mids, [1.0]])[:, None] * d
