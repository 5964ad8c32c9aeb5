"""Fusion: posed RGB-D frames -> one voxelised coloured point cloud, keeping which views see
which points (the room and object stages need per-view visibility).

Frames are back-projected (convention of `ingest.sources.base`), accumulated into a sparse voxel
grid by averaging (position, colour, and per-voxel label votes), then every kept view is
projected against the fused points with a depth test to record which points it sees.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np
import open3d as o3d

from herodb.errors import InvalidArgument
from ingest.config import FusionConfig
from ingest.sources.base import Frame, PointCloud


@dataclass
class View:
    """One frame kept for semantics (a subsample of the capture bounds memory)."""

    index: int
    pose: np.ndarray            # 4 x 4 camera-to-world
    intrinsics: np.ndarray      # 3 x 3
    width: int
    height: int
    color: np.ndarray           # H x W x 3 uint8 (for masks and crops)
    depth: np.ndarray           # H x W float32 metres, 0 where invalid
    point_idx: np.ndarray       # (M,) int64 indices into FusedCloud points visible in this view
    pixel: np.ndarray           # (M,) int64 flat pixel index v * width + u of each visible point
    labels: np.ndarray | None = None     # H x W int32 source semantic ids (oracle setting only)


@dataclass
class FusedCloud:
    xyz: np.ndarray                      # N x 3 float64
    rgb: np.ndarray                      # N x 3 uint8
    normals: np.ndarray | None = None    # N x 3 unit, or None
    semantic: np.ndarray | None = None   # N int32 source labels (oracle setting; never forms objects)
    instance: np.ndarray | None = None   # N int32 ground-truth instance ids (evaluation only)
    label_names: dict[int, str] = field(default_factory=dict)
    views: list[View] = field(default_factory=list)   # empty for point-cloud sources
    camera_positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # F x 3

    def __len__(self) -> int:
        return int(self.xyz.shape[0])


def fuse(frames: Iterable[Frame], config: FusionConfig | None = None,
         progress: Callable[[int, str], None] | None = None) -> FusedCloud:
    """Fuse posed RGB-D frames into a voxel-averaged cloud; keep up to `max_views` evenly spread
    frames as `View`s with the fused points each one sees. `progress(frames_done, name)` is
    called after every frame."""
    cfg = config or FusionConfig()
    grid = _VoxelAccumulator(cfg.voxel_size)
    kept: list[Frame] = []
    keep_stride, cameras, n = 1, [], 0
    for n, frame in enumerate(frames, start=1):
        cameras.append(np.asarray(frame.pose, dtype=np.float64)[:3, 3])
        if (n - 1) % cfg.frame_stride == 0:
            grid.add(*_backproject(frame, cfg))
            if (n - 1) % (keep_stride * cfg.frame_stride) == 0:
                kept.append(frame)
                if len(kept) > cfg.max_views:   # thin to every other kept frame
                    kept, keep_stride = kept[::2], keep_stride * 2
        if progress is not None:
            progress(n, frame.name)
    if n == 0:
        raise InvalidArgument("the source yielded no frames", field="frames")
    cloud = grid.cloud()
    if len(cloud) == 0:
        raise InvalidArgument(f"no valid depth in {n} frames (depth range "
                              f"{cfg.depth_min}-{cfg.depth_max} m)", field="depth")
    cloud.camera_positions = np.asarray(cameras)
    cloud.normals = estimate_normals(cloud.xyz, cfg.normal_radius)
    cloud.views = [_view(f, cloud.xyz, cfg) for f in kept]
    return cloud


def from_point_cloud(pc: PointCloud, config: FusionConfig | None = None) -> FusedCloud:
    """A point-cloud source skips fusion: same points, normals estimated, no views."""
    cfg = config or FusionConfig()
    xyz = np.asarray(pc.xyz, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or len(xyz) == 0:
        raise InvalidArgument(f"point cloud xyz must be a non-empty N x 3 array, got {xyz.shape}",
                              field="xyz")
    if not np.isfinite(xyz).all():
        bad = int(np.flatnonzero(~np.isfinite(xyz).all(axis=1))[0])
        raise InvalidArgument("point cloud has a non-finite coordinate", row=bad, field="xyz")
    return FusedCloud(xyz=xyz, rgb=np.asarray(pc.rgb, dtype=np.uint8),
                      normals=estimate_normals(xyz, cfg.normal_radius),
                      semantic=pc.semantic, instance=pc.instance, label_names=dict(pc.label_names),
                      views=[], camera_positions=np.zeros((0, 3)))


def estimate_normals(xyz: np.ndarray, radius: float) -> np.ndarray:
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=30))
    return np.asarray(pcd.normals)


def _backproject(frame: Frame, cfg: FusionConfig):
    """World points, colours and labels of the valid pixels of one frame (every n-th pixel)."""
    s = cfg.pixel_stride
    depth = np.nan_to_num(np.asarray(frame.depth, dtype=np.float32)[::s, ::s])
    v, u = np.nonzero((depth > cfg.depth_min) & (depth < cfg.depth_max))
    d = depth[v, u]
    u, v = u * s, v * s
    xyz = pixels_to_world(u, v, d, frame.intrinsics, frame.pose)
    rgb = frame.color[v, u]
    labels = frame.labels[v, u] if frame.labels is not None else None
    instances = frame.instances[v, u] if frame.instances is not None else None
    return xyz, rgb, labels, instances


def pixels_to_world(u: np.ndarray, v: np.ndarray, d: np.ndarray, intrinsics: np.ndarray,
                    pose: np.ndarray) -> np.ndarray:
    k = np.asarray(intrinsics, dtype=np.float64)
    cam = np.stack([(u - k[0, 2]) * d / k[0, 0], (v - k[1, 2]) * d / k[1, 1], d], axis=1)
    pose = np.asarray(pose, dtype=np.float64)
    return cam @ pose[:3, :3].T + pose[:3, 3]


def _view(frame: Frame, xyz: np.ndarray, cfg: FusionConfig) -> View:
    """Project the fused points into a frame; a point is visible where it lies within the
    depth tolerance of the frame's measured depth at its pixel."""
    h, w = frame.depth.shape[:2]
    pose = np.asarray(frame.pose, dtype=np.float64)
    cam = (xyz - pose[:3, 3]) @ pose[:3, :3]       # world -> camera (R^T (x - t))
    z = cam[:, 2]
    front = np.flatnonzero(z > cfg.depth_min)
    k = np.asarray(frame.intrinsics, dtype=np.float64)
    u = np.round(cam[front, 0] / z[front] * k[0, 0] + k[0, 2]).astype(np.int64)
    v = np.round(cam[front, 1] / z[front] * k[1, 1] + k[1, 2]).astype(np.int64)
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    front, u, v = front[inside], u[inside], v[inside]
    depth = np.nan_to_num(np.asarray(frame.depth, dtype=np.float32))
    d = depth[v, u]
    tol = np.maximum(cfg.depth_tolerance, 0.02 * d)   # depth noise grows with range
    seen = (d > 0) & (np.abs(z[front] - d) < tol)
    return View(index=frame.index, pose=pose, intrinsics=k, width=w, height=h,
                color=frame.color, depth=depth, point_idx=front[seen], pixel=v[seen] * w + u[seen],
                labels=frame.labels)


class _VoxelAccumulator:
    """Running per-voxel sums of position and colour, and label votes, keyed by voxel index."""

    _OFFSET = 1 << 20

    def __init__(self, voxel_size: float) -> None:
        self.voxel_size = voxel_size
        self.parts: list[tuple[np.ndarray, np.ndarray]] = []
        self.votes: dict[str, list[np.ndarray]] = {"semantic": [], "instance": []}

    def add(self, xyz, rgb, labels, instances) -> None:
        keys = self._keys(xyz)
        uniq, inv = np.unique(keys, return_inverse=True)
        self.parts.append((uniq, _group_sums(inv, len(uniq), np.hstack([xyz, rgb.astype(np.float64)]))))
        for name, values in (("semantic", labels), ("instance", instances)):
            if values is not None:
                self.votes[name].append(_sum_votes(keys, values.astype(np.int64), np.ones(len(keys), np.int64)))
        if len(self.parts) >= 16:
            self._merge()

    def _keys(self, xyz: np.ndarray) -> np.ndarray:
        idx = np.floor(xyz / self.voxel_size).astype(np.int64) + self._OFFSET
        return (idx[:, 0] << 42) | (idx[:, 1] << 21) | idx[:, 2]

    def _merge(self) -> None:
        if len(self.parts) > 1:
            keys = np.concatenate([p[0] for p in self.parts])
            sums = np.concatenate([p[1] for p in self.parts])
            uniq, inv = np.unique(keys, return_inverse=True)
            self.parts = [(uniq, _group_sums(inv, len(uniq), sums))]
        for name, votes in self.votes.items():
            if len(votes) > 1:
                v = np.concatenate(votes)
                self.votes[name] = [_sum_votes(v[:, 0], v[:, 1], v[:, 2])]

    def cloud(self) -> FusedCloud:
        self._merge()
        if not self.parts:
            return FusedCloud(xyz=np.zeros((0, 3)), rgb=np.zeros((0, 3), np.uint8))
        keys, sums = self.parts[0]
        count = sums[:, 6:7]
        cloud = FusedCloud(xyz=sums[:, :3] / count,
                           rgb=np.clip(np.round(sums[:, 3:6] / count), 0, 255).astype(np.uint8))
        for name, votes in self.votes.items():
            if votes:
                setattr(cloud, name, _majority(keys, votes[0]))
        return cloud


def _group_sums(inv: np.ndarray, n: int, values: np.ndarray) -> np.ndarray:
    """Per group: column sums of `values` (N x 6, or N x 7 with a count column), and the count."""
    cols = [np.bincount(inv, weights=values[:, j], minlength=n) for j in range(values.shape[1])]
    if values.shape[1] == 6:
        cols.append(np.bincount(inv, minlength=n).astype(np.float64))
    return np.stack(cols, axis=1)


def _sum_votes(keys: np.ndarray, labels: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Rows (voxel key, label, count) with repeated (key, label) pairs summed."""
    uniq, inv = np.unique(keys, return_inverse=True)
    lab, lab_inv = np.unique(labels, return_inverse=True)
    pair = inv.astype(np.int64) * len(lab) + lab_inv
    pairs, pair_inv = np.unique(pair, return_inverse=True)
    total = np.bincount(pair_inv, weights=counts).astype(np.int64)
    return np.column_stack([uniq[pairs // len(lab)], lab[pairs % len(lab)], total])


def _majority(keys: np.ndarray, votes: np.ndarray) -> np.ndarray:
    """Per voxel key (sorted), the label with most votes; votes rows are (key, label, count)."""
    order = np.lexsort((-votes[:, 2], votes[:, 0]))      # by key, most votes first
    votes = votes[order]
    first = np.r_[True, votes[1:, 0] != votes[:-1, 0]]
    best_keys, best_labels = votes[first, 0], votes[first, 1]
    out = np.zeros(len(keys), dtype=np.int32)
    pos = np.clip(np.searchsorted(best_keys, keys), 0, len(best_keys) - 1)
    hit = best_keys[pos] == keys
    out[hit] = best_labels[pos[hit]]
    return out
