"""Floors: height histogram, peaks, DBSCAN grouping of peaks into slabs, floor intervals
(paper appendix 1).

The histogram of point heights (bin 0.01 m, optionally only near-horizontal surfaces) is
smoothed, its local maxima within +-0.2 m above `peak_ratio` of the strongest one are grouped by
DBSCAN into slabs (one physical slab gives the ceiling below and the floor above), and the
space between consecutive slabs at least `min_floor_height` apart is one floor. A scan without
two such slabs (one room, ceiling unseen, sloped or noisy floor) is one floor spanning its points.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d, maximum_filter1d

from ingest.config import FloorsConfig
from ingest.fusion import FusedCloud


@dataclass
class FloorInterval:
    level: int          # 0 = lowest
    z_floor: float
    z_ceiling: float


def detect_floors(cloud: FusedCloud, config: FloorsConfig | None = None) -> list[FloorInterval]:
    cfg = config or FloorsConfig()
    z = cloud.xyz[:, 2]
    if cfg.horizontal_only and cloud.normals is not None:
        flat = np.abs(cloud.normals[:, 2]) > 0.9
        if flat.sum() > 0.05 * len(z):
            z = z[flat]
    hi = float(np.percentile(cloud.xyz[:, 2], 99.5))
    hist, heights = _histogram(z, cfg)
    slabs = _slabs(hist, heights, cfg)
    floors = [(a[1], b[0]) for a, b in zip(slabs, slabs[1:]) if b[0] - a[1] >= cfg.min_floor_height]
    if slabs and hi - slabs[-1][1] >= cfg.min_floor_height:   # top floor with its ceiling unseen
        floors.append((slabs[-1][1], hi))
    if not floors:
        floors = [(_single_floor(z, hist, heights, cfg), hi)]
    elif np.mean(z < floors[0][0] - 0.1) >= 0.1:   # the lowest "floor" was furniture on a smeared floor
        floors[0] = (float(np.percentile(z, 2)), floors[0][1])
    return [FloorInterval(i, float(a), float(b)) for i, (a, b) in enumerate(floors)]


def _single_floor(z: np.ndarray, hist: np.ndarray, heights: np.ndarray, cfg: FloorsConfig) -> float:
    """Floor height of a one-floor scan: the lowest clear horizontal maximum (a kitchen counter
    may be the strongest one when little floor is seen); when many horizontal points lie below
    it (a sloped floor smears its peak), a low percentile of the heights."""
    low = np.flatnonzero(_maxima(hist, cfg, cfg.single_floor_ratio))
    if len(low) and np.mean(z < heights[low[0]] - 0.1) < 0.1:
        return float(heights[low[0]])
    return float(np.percentile(z, 2))


def _histogram(z: np.ndarray, cfg: FloorsConfig) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed point density per height bin, and the bin centres."""
    edges = np.arange(z.min() - cfg.bin_size, z.max() + 2 * cfg.bin_size, cfg.bin_size)
    hist, _ = np.histogram(z, bins=edges)
    return gaussian_filter1d(hist.astype(np.float64), cfg.smooth / cfg.bin_size), edges[:-1] + cfg.bin_size / 2


def _maxima(hist: np.ndarray, cfg: FloorsConfig, ratio: float, window: float | None = None) -> np.ndarray:
    """Bins that are the maximum within +-window (default peak_window) and above `ratio` of the
    global maximum."""
    half = cfg.peak_window if window is None else window
    size = 2 * int(round(half / cfg.bin_size)) + 1
    return (hist == maximum_filter1d(hist, size, mode="constant")) & \
        (hist >= ratio * hist.max()) & (hist > 0)


def _slabs(hist: np.ndarray, heights: np.ndarray, cfg: FloorsConfig) -> list[tuple[float, float]]:
    """(lower, upper) heights of the horizontal slabs: the strong maxima grouped as DBSCAN with
    min_samples=1 does (single linkage: a new group wherever the gap to the previous maximum
    exceeds eps), counted in bins so that a gap of exactly eps is one group, not float noise's
    choice (and without scikit-learn's import, which costs more than the floors); within a
    group's span the two densest fine-scale maxima are the slab's faces (the ceiling below and
    the floor above, which the +-0.2 m window may have fused into one peak)."""
    idx = np.flatnonzero(_maxima(hist, cfg, cfg.peak_ratio))
    if len(idx) == 0:
        return []
    fine = np.flatnonzero(_maxima(hist, cfg, 0.0, window=2 * cfg.smooth))
    gaps = np.diff(idx, prepend=idx[0]) * cfg.bin_size      # metres to the previous maximum
    groups = np.cumsum(gaps > cfg.slab_eps + 1e-9)
    slabs = []
    for g in np.unique(groups):
        members = idx[groups == g]
        top = hist[members].max()
        lo, hi = heights[members].min() - cfg.peak_window, heights[members].max() + cfg.peak_window
        faces = fine[(heights[fine] >= lo) & (heights[fine] <= hi) & (hist[fine] >= cfg.face_ratio * top)]
        best = faces[np.argsort(-hist[faces])[:2]] if len(faces) else members[:1]
        slabs.append((float(heights[best].min()), float(heights[best].max())))
    return sorted(slabs)


def assign_floors(z: np.ndarray, floors: list[FloorInterval]) -> np.ndarray:
    """Floor index of each height: the floor whose interval holds it; below the lowest floor
    counts as the lowest, above the top as the top, between two floors (in a slab) the nearer."""
    if len(floors) == 1:
        return np.zeros(len(z), dtype=np.int64)
    # boundaries halfway between one floor's ceiling and the next floor's floor
    cuts = np.array([(a.z_ceiling + b.z_floor) / 2 for a, b in zip(floors, floors[1:])])
    return np.searchsorted(cuts, z).astype(np.int64)
