"""Fusion: posed RGB-D frames -> one voxelised coloured point cloud, keeping which views see
which points (the room and object stages need per-view visibility).

Frames are integrated into a truncated signed distance field (Open3D's VoxelBlockGrid, the
standard KinectFusion-style fusion; convention of `ingest.sources.base`), whose zero crossing
gives the surface points, colours and normals; ground-truth label pixels are back-projected and
voted per voxel. Then every kept view is projected against the fused points with a depth test
to record which points it sees.
"""
from __future__ import annotations

from collections import deque
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass, field
import os
import queue
import threading
from typing import Callable, Iterable, Iterator

import numpy as np
import open3d as o3d
import open3d.core as o3c
from scipy.spatial import cKDTree

from herodb.errors import InvalidArgument
from ingest.config import FusionConfig
from ingest.sources.base import Frame, PointCloud

_CPU = o3c.Device("CPU:0")
_THREADS = 2     # frames' parts and views computed side by side (numpy releases the GIL)


def fusion_threads() -> int:
    """Threads for frames' parts and views: `_THREADS`, or fewer where the process has a smaller
    CPU share. Ray sets OMP_NUM_THREADS to a task's CPUs (1 for a fleet build), which the
    OpenMP, BLAS, torch and Arrow pools follow; two builds on two cores then run no extra
    fusion thread each. The result is the same for any count."""
    share = os.environ.get("OMP_NUM_THREADS", "").strip()
    return max(1, min(_THREADS, int(share))) if share.isdigit() else _THREADS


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
    """Fuse posed RGB-D frames into one point per voxel: by `fusion.method` "points" (every
    n-th pixel back-projected and averaged per voxel, PCA normals, labels voted per voxel) or
    "tsdf" (Open3D's VoxelBlockGrid; surface zero crossings, TSDF-gradient normals, ghost
    surfaces dropped, labels of the kept frames' pixels voted to the nearest point). Keep up to
    `max_views` evenly spread frames as `View`s with the fused points each one sees. Frames are
    decoded ahead on a thread; frames' parts and the views are computed on two more, and the
    result is the same as on one. `progress(frames_done, name)` is called after every frame
    read."""
    cfg = config or FusionConfig()
    fusers = {"tsdf": _Tsdf, "points": _VoxelAccumulator}
    if cfg.method not in fusers:
        raise InvalidArgument(f"unknown fusion method {cfg.method!r}; methods: tsdf, points",
                              field="fusion.method")
    fuser = fusers[cfg.method](cfg)
    kept: list[Frame] = []
    keep_stride, cameras, n = 1, [], 0
    threads = fusion_threads()
    with ThreadPoolExecutor(threads, thread_name_prefix="fusion") as pool:
        parts: deque = deque()        # frames' parts in frame order, a few computed ahead
        for n, frame in enumerate(prefetch(frames), start=1):
            cameras.append(np.asarray(frame.pose, dtype=np.float64)[:3, 3])
            if (n - 1) % cfg.frame_stride == 0:
                parts.append(pool.submit(fuser.part, frame))
                if len(parts) > 2 * threads:
                    fuser.add(parts.popleft().result())
                if (n - 1) % (keep_stride * cfg.frame_stride) == 0:
                    kept.append(frame)
                    if len(kept) > cfg.max_views:   # thin to every other kept frame
                        kept, keep_stride = kept[::2], keep_stride * 2
            if progress is not None:
                progress(n, frame.name)
        while parts:
            fuser.add(parts.popleft().result())
        if n == 0:
            raise InvalidArgument("the source yielded no frames", field="frames")
        cloud = fuser.cloud()
        if len(cloud) == 0:
            raise InvalidArgument(f"no valid depth in {n} frames (depth range "
                                  f"{cfg.depth_min}-{cfg.depth_max} m)", field="depth")
        cloud.camera_positions = np.asarray(cameras)
        if cfg.method == "points":
            cloud.views = _views(cloud, kept, cfg, pool)[0]
            return cloud
        cloud.views = _views_without_ghosts(cloud, kept, cfg, pool)
    names = [name for name in ("labels", "instances") if any(getattr(f, name) is not None
                                                             for f in kept)]
    for name, voted in zip(names, _vote(cloud, kept, names, cfg)):
        setattr(cloud, {"labels": "semantic", "instances": "instance"}[name], voted)
    return cloud


def prefetch(items: Iterable[Frame], ahead: int = 2) -> Iterator[Frame]:
    """`items` produced on a worker thread, up to `ahead` in advance (decoding overlaps the
    integration; both release the GIL); an exception in the producer is raised here."""
    q: queue.Queue = queue.Queue(maxsize=ahead)
    done, stop = object(), threading.Event()

    def produce() -> None:
        try:
            for item in items:
                while not stop.is_set():
                    try:
                        q.put((item, None), timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put((done, None))
        except BaseException as exc:   # handed to the consumer, which re-raises it
            q.put((done, exc))

    worker = threading.Thread(target=produce, name="frame-prefetch", daemon=True)
    worker.start()
    try:
        while True:
            item, exc = q.get()
            if item is done:
                if exc is not None:
                    raise exc
                return
            yield item
    finally:
        stop.set()
        worker.join()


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
    depth = np.asarray(frame.depth, dtype=np.float32)[::s, ::s]      # NaN fails both tests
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
    cam = np.stack([(u - k[0, 2]) * d / k[0, 0], (v - k[1, 2]) * d / k[1, 1], d])   # 3 x N
    pose = np.asarray(pose, dtype=np.float64)
    return (pose[:3, :3] @ cam + pose[:3, 3:4]).T


def _views(cloud: FusedCloud, frames: list[Frame], cfg: FusionConfig, pool: Executor
           ) -> tuple[list[View], np.ndarray]:
    """The frames' views of the cloud (projected on `pool`'s threads), and per point how many
    of them see through it."""
    xyz_t = np.ascontiguousarray(cloud.xyz.T)     # 3 x N: fast small-matrix products
    through = np.zeros(len(cloud), np.int64)
    views = []
    for view, seen_through in pool.map(lambda f: _view(f, xyz_t, cfg), frames):
        views.append(view)
        through[seen_through] += 1
    return views, through


def _views_without_ghosts(cloud: FusedCloud, frames: list[Frame], cfg: FusionConfig,
                          pool: Executor) -> list[View]:
    """The kept frames' views of the cloud, after dropping the TSDF's ghost surfaces: zero
    crossings the truncation band leaves behind depth edges, in space the views see through
    (more views measure depth beyond such a point than at it)."""
    views, through = _views(cloud, frames, cfg, pool)
    seen = np.bincount(np.concatenate([v.point_idx for v in views] + [np.zeros(0, np.int64)]),
                       minlength=len(cloud))
    keep = through <= seen
    if keep.all():
        return views
    new_index = np.cumsum(keep) - 1
    cloud.xyz, cloud.rgb, cloud.normals = cloud.xyz[keep], cloud.rgb[keep], cloud.normals[keep]
    for v in views:
        ok = keep[v.point_idx]
        v.point_idx, v.pixel = new_index[v.point_idx[ok]], v.pixel[ok]
    return views


def _view(frame: Frame, xyz_t: np.ndarray, cfg: FusionConfig) -> tuple[View, np.ndarray]:
    """Project the fused points (3 x N) into a frame; a point is visible where it lies within
    the depth tolerance of the frame's measured depth at its pixel. Also the (distinct) points
    the frame sees through (measured depth beyond them)."""
    h, w = frame.depth.shape[:2]
    pose = np.asarray(frame.pose, dtype=np.float64)
    cam = pose[:3, :3].T @ (xyz_t - pose[:3, 3:4])     # world -> camera (R^T (x - t))
    z = cam[2]
    front = np.flatnonzero(z > cfg.depth_min)
    k = np.asarray(frame.intrinsics, dtype=np.float64)
    zf = z[front]
    u = np.round(cam[0, front] / zf * k[0, 0] + k[0, 2]).astype(np.int64)
    v = np.round(cam[1, front] / zf * k[1, 1] + k[1, 2]).astype(np.int64)
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    front, u, v = front[inside], u[inside], v[inside]
    depth = np.asarray(frame.depth, dtype=np.float32)
    depth = np.where(depth > 0, depth, np.float32(0))     # NaN -> 0 (invalid)
    d = depth[v, u]
    tol = np.maximum(cfg.depth_tolerance, 0.02 * d)   # depth noise grows with range
    seen = (d > 0) & (np.abs(z[front] - d) < tol)
    through = front[(d > 0) & (d > z[front] + tol)]
    return View(index=frame.index, pose=pose, intrinsics=k, width=w, height=h,
                color=frame.color, depth=depth, point_idx=front[seen], pixel=v[seen] * w + u[seen],
                labels=frame.labels), through


class _VoxelAccumulator:
    """fusion.method "points": every `pixel_stride`-th pixel back-projected and averaged per
    voxel (position, colour; label votes), normals from each point's neighbourhood. Running
    per-voxel sums keyed by voxel index; each part's label votes are (row of its voxel, label,
    count), so merging parts re-indexes them through the one `unique` of the voxel keys."""

    _OFFSET = 1 << 20
    _NAMES = ("semantic", "instance")

    def __init__(self, cfg: FusionConfig) -> None:
        self.cfg, self.voxel_size = cfg, cfg.voxel_size
        # per part: (sorted voxel keys, sums per key, {vote name: (key row, label, count) rows})
        self.parts: list[tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]] = []

    def part(self, frame: Frame) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """One frame's part (its own voxels, sums and votes); thread-safe: frames' parts are
        computed side by side and `add`ed in frame order."""
        xyz, rgb, labels, instances = _backproject(frame, self.cfg)
        uniq, inv = np.unique(self._keys(xyz), return_inverse=True)
        votes = {name: _count_votes(inv, values.astype(np.int64))
                 for name, values in zip(self._NAMES, (labels, instances)) if values is not None}
        return uniq, _group_sums(inv, len(uniq), xyz, rgb), votes

    def add(self, part: tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]) -> None:
        self.parts.append(part)
        if len(self.parts) >= 16:
            self._merge()

    def _keys(self, xyz: np.ndarray) -> np.ndarray:
        idx = np.floor(xyz / self.voxel_size).astype(np.int64) + self._OFFSET
        return (idx[:, 0] << 42) | (idx[:, 1] << 21) | idx[:, 2]

    def _merge(self) -> None:
        if len(self.parts) <= 1:
            return
        keys = np.concatenate([p[0] for p in self.parts])
        sums = np.concatenate([p[1] for p in self.parts])
        uniq, inv = _unique_runs(keys)
        offsets = np.cumsum([0] + [len(p[0]) for p in self.parts])
        votes = {}
        for name in self._NAMES:
            rows = [np.column_stack([inv[o + p[2][name][:, 0]], p[2][name][:, 1:]])
                    for o, p in zip(offsets, self.parts) if name in p[2]]
            if rows:
                v = np.concatenate(rows)
                votes[name] = _count_votes(v[:, 0], v[:, 1], v[:, 2], runs=True)
        self.parts = [(uniq, _group_sums(inv, len(uniq), sums), votes)]

    def cloud(self) -> FusedCloud:
        self._merge()
        if not self.parts:
            return FusedCloud(xyz=np.zeros((0, 3)), rgb=np.zeros((0, 3), np.uint8))
        keys, sums, votes = self.parts[0]
        count = sums[:, 6:7]
        cloud = FusedCloud(xyz=sums[:, :3] / count,
                           rgb=np.clip(np.round(sums[:, 3:6] / count), 0, 255).astype(np.uint8))
        cloud.normals = estimate_normals(cloud.xyz, self.cfg.normal_radius)
        for name, v in votes.items():
            setattr(cloud, name, _majority(len(keys), v))
        return cloud


def _group_sums(inv: np.ndarray, n: int, *values: np.ndarray) -> np.ndarray:
    """Per group: column sums of the `values` (xyz and rgb; or one N x 7 array of sums with a
    count column), then the count when not given."""
    cols = [np.bincount(inv, weights=v[:, j], minlength=n) for v in values
            for j in range(v.shape[1])]
    if len(cols) == 6:
        cols.append(np.bincount(inv, minlength=n).astype(np.float64))
    return np.stack(cols, axis=1)


def _unique_runs(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`np.unique(values, return_inverse=True)` of values that are a few sorted runs one after
    another (the parts a merge joins): a stable sort (timsort) merges the runs instead of
    sorting afresh; equal values get the same index either way, so the result is the same."""
    order = np.argsort(values, kind="stable")
    ordered = values[order]
    first = np.empty(len(values), bool)
    first[:1] = True
    np.not_equal(ordered[1:], ordered[:-1], out=first[1:])
    inverse = np.empty(len(values), np.int64)
    inverse[order] = np.cumsum(first) - 1
    return ordered[first], inverse


def _distinct(values: np.ndarray, runs: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """`np.unique(values, return_inverse=True)` of non-negative int64 values; through a
    bincount (no sort) when their range is small, or by merging them when they are sorted
    runs (`runs`)."""
    top = int(values.max()) if len(values) else 0
    if len(values) and values.min() >= 0 and top <= 4 * len(values) + 4096:
        present = np.flatnonzero(np.bincount(values, minlength=top + 1))
        lookup = np.zeros(top + 1, np.int64)
        lookup[present] = np.arange(len(present))
        return present, lookup[values]
    if runs:
        return _unique_runs(values)
    uniq, inv = np.unique(values, return_inverse=True)
    return uniq, inv.ravel()


def _count_votes(rows: np.ndarray, labels: np.ndarray, counts: np.ndarray | None = None,
                 runs: bool = False) -> np.ndarray:
    """Rows (row, label, count), sorted by row then label, with repeated (row, label) pairs
    summed (`counts` per input pair, 1 when not given). `runs`: the (row, label) pairs are
    sorted runs (parts' votes, each sorted, re-indexed in order by a merge)."""
    lab, lab_inv = _distinct(labels)
    pairs, pair_inv = _distinct(rows.astype(np.int64) * len(lab) + lab_inv, runs)
    total = np.bincount(pair_inv, weights=counts, minlength=len(pairs)).astype(np.int64)
    return np.column_stack([pairs // len(lab), lab[pairs % len(lab)], total])


def _majority(n: int, votes: np.ndarray) -> np.ndarray:
    """Per row 0..n-1, the label with most votes (the smallest label on a tie; 0 for rows
    without votes); votes rows are (row, label, count), sorted by row then label."""
    out = np.zeros(n, dtype=np.int32)
    if not len(votes):
        return out
    order = np.lexsort((-votes[:, 2], votes[:, 0]))      # by row, most votes first
    votes = votes[order]
    first = np.r_[True, votes[1:, 0] != votes[:-1, 0]]
    out[votes[first, 0]] = votes[first, 1]
    return out


class _Tsdf:
    """Open3D's VoxelBlockGrid TSDF at `voxel_size` on the CPU, integrating every
    `pixel_stride`-th depth pixel; its surface comes out as one point per voxel."""

    def __init__(self, cfg: FusionConfig) -> None:
        self.cfg = cfg
        self.grid = o3d.t.geometry.VoxelBlockGrid(
            attr_names=("tsdf", "weight", "color"),
            attr_dtypes=(o3c.float32, o3c.float32, o3c.float32), attr_channels=((1), (1), (3)),
            voxel_size=cfg.voxel_size, block_resolution=8, block_count=1000, device=_CPU)
        # the grid's samples sit half a voxel off the world's lattice: a plane on a lattice plane
        # (generated houses are axis-aligned at round coordinates) would fall exactly on the
        # samples, where the TSDF's zero crossings are ill-defined
        self.shift = np.eye(4)
        self.shift[:3, 3] = cfg.voxel_size / 2

    def part(self, frame: Frame) -> tuple | None:
        """One frame's images and cameras as the grid takes them (None: no valid depth);
        thread-safe, `add`ed in frame order."""
        s, cfg = self.cfg.pixel_stride, self.cfg
        depth = np.asarray(frame.depth, dtype=np.float32)[::s, ::s]
        depth = np.where(depth > cfg.depth_min, depth, np.float32(0))    # NaN and near: invalid
        if not (depth > 0).any():
            return None
        color = np.asarray(frame.color)[::s, ::s].astype(np.float32) / np.float32(255)
        k = np.asarray(frame.intrinsics, dtype=np.float64).copy()
        k[:2] /= s
        k[:2, 2] += 0.5       # Open3D truncates a voxel's projection to a pixel: make it round
        extrinsic = np.linalg.inv(self.shift @ np.asarray(frame.pose, dtype=np.float64))
        return np.ascontiguousarray(depth), color, k, extrinsic

    def add(self, part: tuple | None) -> None:
        if part is None:
            return
        depth, color, k, extrinsic_np = part
        cfg = self.cfg
        intrinsic, extrinsic = o3c.Tensor(k), o3c.Tensor(extrinsic_np)
        depth_im = o3d.t.geometry.Image(o3c.Tensor(depth))
        color_im = o3d.t.geometry.Image(o3c.Tensor(color))
        trunc = cfg.sdf_trunc / cfg.voxel_size
        blocks = self.grid.compute_unique_block_coordinates(
            depth_im, intrinsic, extrinsic, 1.0, cfg.depth_max, trunc)
        self.grid.integrate(blocks, depth_im, color_im, intrinsic, intrinsic, extrinsic, 1.0,
                            cfg.depth_max, trunc)

    def cloud(self) -> FusedCloud:
        if self.grid.hashmap().size() == 0:
            return FusedCloud(xyz=np.zeros((0, 3)), rgb=np.zeros((0, 3), np.uint8))
        pcd = self.grid.extract_point_cloud(self.cfg.min_weight)
        if pcd.is_empty():
            return FusedCloud(xyz=np.zeros((0, 3)), rgb=np.zeros((0, 3), np.uint8))
        xyz = pcd.point.positions.numpy().astype(np.float64) - self.shift[:3, 3]
        keep = _one_per_voxel(self.cfg.voxel_size, xyz)
        xyz = xyz[keep]
        rgb = pcd.point.colors.numpy()[keep].astype(np.float64) * 255.0
        normals = pcd.point.normals.numpy()[keep].astype(np.float64)
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        ok = length[:, 0] > 1e-9
        normals[ok] /= length[ok]
        if not ok.all():     # opposite gradients cancelled: the neighbourhood's plane instead
            normals[~ok] = estimate_normals(xyz, self.cfg.normal_radius)[~ok]
        return FusedCloud(xyz=xyz, rgb=np.clip(np.round(rgb), 0, 255).astype(np.uint8),
                          normals=normals)


def _one_per_voxel(voxel_size: float, xyz: np.ndarray) -> np.ndarray:
    """Indices of one of the TSDF's zero crossings (up to three per voxel, on its edges) per
    voxel `floor(xyz / voxel_size)`. One crossing, not their mean: where two surfaces meet in a
    voxel (a wall on a floor) the mean would float between them."""
    _, first = np.unique(np.floor(xyz / voxel_size).astype(np.int64), axis=0, return_index=True)
    return np.sort(first)


def _vote(cloud: FusedCloud, frames: list[Frame], names: list[str], cfg: FusionConfig
          ) -> list[np.ndarray]:
    """Per `names` ("labels", "instances") and point, the value of most of the kept frames'
    pixels (every `pixel_stride`-th) whose depth lands nearest to it (within a voxel); a point
    with no such pixel takes its nearest voted neighbour's (0 when none is near). Nearest, not
    same voxel: a voxel where a wall meets the floor holds both surfaces' pixels. One nearest
    point search per frame serves every name."""
    if not names:
        return []
    tree = cKDTree(cloud.xyz)
    idx: dict[str, list[np.ndarray]] = {name: [] for name in names}
    val: dict[str, list[np.ndarray]] = {name: [] for name in names}
    s = cfg.pixel_stride
    for frame in frames:
        images = {name: getattr(frame, name) for name in names if getattr(frame, name) is not None}
        if not images:
            continue
        depth = np.asarray(frame.depth, dtype=np.float32)[::s, ::s]
        v, u = np.nonzero((depth > cfg.depth_min) & (depth < cfg.depth_max))
        d, u, v = depth[v, u], u * s, v * s
        dist, near = tree.query(pixels_to_world(u, v, d, frame.intrinsics, frame.pose),
                                distance_upper_bound=cfg.voxel_size, workers=-1)
        hit = np.isfinite(dist)
        for name, image in images.items():
            idx[name].append(near[hit])
            val[name].append(np.asarray(image)[v[hit], u[hit]].astype(np.int64))
    return [_nearest_majority(cloud, idx[name], val[name], cfg) for name in names]


def _nearest_majority(cloud: FusedCloud, idx_parts: list[np.ndarray], val_parts: list[np.ndarray],
                      cfg: FusionConfig) -> np.ndarray:
    """Per point, the value voted most for it (pixel point indices `idx_parts`, values
    `val_parts`), or its nearest voted neighbour's within two voxels, else 0."""
    out = np.zeros(len(cloud), dtype=np.int32)
    if not idx_parts or not sum(len(i) for i in idx_parts):
        return out
    idx, val = np.concatenate(idx_parts), np.concatenate(val_parts)
    labels, lab = np.unique(val, return_inverse=True)
    pairs, count = np.unique(idx * len(labels) + lab, return_counts=True)
    point, label = pairs // len(labels), pairs % len(labels)
    order = np.lexsort((-count, point))                 # by point, most votes first
    point, label = point[order], label[order]
    first = np.r_[True, point[1:] != point[:-1]]
    out[point[first]] = labels[label[first]]
    voted = np.zeros(len(cloud), bool)
    voted[point[first]] = True
    missing = np.flatnonzero(~voted)
    if len(missing):
        known = np.flatnonzero(voted)
        dist, near = cKDTree(cloud.xyz[known]).query(cloud.xyz[missing],
                                                     distance_upper_bound=2 * cfg.voxel_size)
        found = np.isfinite(dist)
        out[missing[found]] = out[known[near[found]]]
    return out
