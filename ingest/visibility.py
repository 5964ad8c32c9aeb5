"""Visibility Purification Strategy (paper Sec. 3.2): room embeddings from the views taken in
the room, weighted by how much of the room each view sees.

For view i in room j, its depth is back-projected and rasterised on the floor's BEV grid; the
share of room j's cells it covers is the visibility weight w_i (a view from the doorway looking
into the next room covers little of its own). Visibility-weighted K-means over the views'
image embeddings picks, per cluster, the view nearest the centroid; the room embedding is the
w-weighted sum of those representatives. `purify=False` is the plain K-means ablation
(unweighted clustering, representatives averaged).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from ingest.config import VisibilityConfig
from ingest.floors import FloorInterval, assign_floors
from ingest.fusion import View, pixels_to_world
from ingest.rooms import FloorLayout


@dataclass
class RoomViews:
    """Which kept views were taken in which room, and their visibility weights."""

    room_of_view: np.ndarray      # (V,) int: index into the flat room list, -1 outside every room
    weight: np.ndarray            # (V,) float in [0, 1]: share of that room's cells the view sees


def assign_views(views: list[View], floors: list[FloorInterval], layouts: list[FloorLayout],
                 config: VisibilityConfig | None = None) -> RoomViews:
    """Each view belongs to the room under its camera; its weight is its coverage of that room."""
    cfg = config or VisibilityConfig()
    offsets = np.cumsum([0] + [len(l.rooms) for l in layouts])
    room_of_view = np.full(len(views), -1, dtype=np.int64)
    weight = np.zeros(len(views))
    if not views:
        return RoomViews(room_of_view, weight)
    centres = np.array([v.pose[:3, 3] for v in views])
    which = assign_floors(centres[:, 2], floors)
    for i, view in enumerate(views):
        layout = layouts[which[i]]
        if not layout.rooms:
            continue
        r, c = layout.grid.cells(centres[i:i + 1, :2])
        k = int(layout.labels[r[0], c[0]])
        if k == 0:
            continue
        room_of_view[i] = offsets[which[i]] + k - 1
        weight[i] = coverage(view, layout, layout.rooms[k - 1].mask, floors[which[i]], cfg.pixel_stride)
    return RoomViews(room_of_view, weight)


def coverage(view: View, layout: FloorLayout, room_mask: np.ndarray, floor: FloorInterval,
             stride: int) -> float:
    """Share of the room's BEV cells that the view's back-projected depth falls on."""
    depth = view.depth[::stride, ::stride]
    v, u = np.nonzero(depth > 0)
    xyz = pixels_to_world(u * stride, v * stride, depth[v, u], view.intrinsics, view.pose)
    xyz = xyz[(xyz[:, 2] >= floor.z_floor - 0.1) & (xyz[:, 2] <= floor.z_ceiling + 0.1)]
    # close the gaps between the sparse samples' cells
    seen = ndimage.binary_dilation(layout.grid.rasterize(xyz[:, :2]), np.ones((3, 3), bool))
    return float((seen & room_mask).sum() / max(1, room_mask.sum()))


def room_embedding(features: np.ndarray, weights: np.ndarray, config: VisibilityConfig | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(unit room vector, indices of the representative views) from the views' unit image
    embeddings `features` (N x D) and their visibility weights."""
    cfg = config or VisibilityConfig()
    n = len(features)
    if n == 0:
        raise ValueError("a room embedding needs at least one view")
    w = np.asarray(weights, dtype=np.float64) if cfg.purify else np.ones(n)
    if w.sum() <= 0:          # no view sees its room: fall back to equal weights
        w = np.ones(n)
    k = min(cfg.clusters, int((w > 0).sum()), len(np.unique(features, axis=0)))
    from sklearn.cluster import KMeans     # here: a build without image embeddings never pays its import
    km = KMeans(n_clusters=k, n_init=4, random_state=cfg.seed).fit(features, sample_weight=w)
    reps = []
    for c in range(k):
        members = np.flatnonzero(km.labels_ == c)
        if len(members):
            d = np.linalg.norm(features[members] - km.cluster_centers_[c], axis=1)
            reps.append(int(members[np.argmin(d)]))
    reps = np.array(sorted(set(reps)))
    agg = (w[reps, None] * features[reps]).sum(axis=0)
    norm = np.linalg.norm(agg)
    return (agg / norm if norm > 0 else features[reps].mean(axis=0)).astype(np.float32), reps
