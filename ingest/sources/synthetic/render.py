"""Ray-cast rendering of a house with Open3D's RaycastingScene: colour (flat per-object colour
with simple shading by surface normal), depth in metres (optionally with seeded sensor noise and
holes), and per-pixel ground-truth category and instance ids.

All surfaces go into one triangle mesh; a per-triangle table maps the hit primitive to its
colour, category and instance, so a frame is one `cast_rays` call plus array lookups.
Cameras follow `ingest/sources/base.py`: OpenCV axes, 4x4 camera-to-world poses, world z up.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import open3d as o3d

from .categories import CEILING_COLOUR, FLOOR_COLOURS, RAILING_COLOUR, STAIRS_COLOUR
from .model import House

# the 12 triangles of a box over its 8 corners (corner i has bit 0 -> x max, bit 1 -> y, bit 2 -> z)
_BOX_TRIS = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
                      [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]])
_CORNERS = np.array([[(i >> 0) & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], float)
_LIGHT = np.array([0.35, 0.55, 0.76]) / np.linalg.norm([0.35, 0.55, 0.76])


def intrinsics(width: int = 640, height: int = 480, hfov_deg: float = 90.0) -> np.ndarray:
    """Pinhole intrinsics with square pixels and the principal point at the image centre."""
    f = (width / 2) / math.tan(math.radians(hfov_deg) / 2)
    return np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]])


@dataclass(frozen=True)
class DepthNoise:
    """Structured-light style depth errors: Gaussian noise growing with depth squared, readings
    dropped beyond `max_range`, and random holes in blocks of `hole_size` pixels."""

    sigma0: float = 0.0012          # metres at 0.4 m
    sigma2: float = 0.0019          # metres per (metre beyond 0.4 m)^2
    hole_fraction: float = 0.02
    hole_size: int = 8
    max_range: float = 8.0


@dataclass
class Rendered:
    color: np.ndarray               # H x W x 3 uint8
    depth: np.ndarray               # H x W float32 metres, 0 where nothing was hit (or a hole)
    labels: np.ndarray              # H x W int32 category ids (categories.LABEL_NAMES)
    instances: np.ndarray           # H x W int32 instance ids (0 = structure or nothing)


def _box(lo, hi) -> np.ndarray:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return lo + _CORNERS * (hi - lo)


class Renderer:
    def __init__(self, house: House, width: int = 640, height: int = 480, hfov_deg: float = 90.0,
                 noise: DepthNoise | None = None) -> None:
        self.house, self.width, self.height, self.noise = house, width, height, noise
        self.K = intrinsics(width, height, hfov_deg)
        verts, tris, colour, cat, inst = [], [], [], [], []

        def add(v: np.ndarray, t: np.ndarray, rgb, category: int, instance: int) -> None:
            tris.append(t + sum(len(x) for x in verts))
            verts.append(v)
            colour.append(np.tile(rgb, (len(t), 1)))
            cat.append(np.full(len(t), category))
            inst.append(np.full(len(t), instance))

        for s in house.structure:
            rgb = {"wall": house.wall_color, "ceiling": CEILING_COLOUR, "stairs": STAIRS_COLOUR,
                   "railing": RAILING_COLOUR}.get(s.kind)
            if rgb is None:   # floor pieces take the colour of the room they lie in
                rgb = self._floor_colour(s.floor, s.bbox_min, s.bbox_max)
            add(_box(s.bbox_min, s.bbox_max), _BOX_TRIS, rgb, s.category_id, 0)
        for o in house.objects:
            if o.shape == "sphere":
                radius = (o.bbox_max[0] - o.bbox_min[0]) / 2
                m = o3d.geometry.TriangleMesh.create_sphere(radius, resolution=12)
                v = np.asarray(m.vertices) + np.asarray(o.centroid)
                add(v, np.asarray(m.triangles), o.color, o.category_id, o.instance_id)
            else:
                add(_box(o.bbox_min, o.bbox_max), _BOX_TRIS, o.color, o.category_id, o.instance_id)
        v_all, t_all = np.concatenate(verts), np.concatenate(tris)
        n = np.cross(v_all[t_all[:, 1]] - v_all[t_all[:, 0]], v_all[t_all[:, 2]] - v_all[t_all[:, 0]])
        self._normals = (n / np.linalg.norm(n, axis=1, keepdims=True)).astype(np.float32)
        self._colour = np.concatenate(colour).astype(np.float32)
        self._cat = np.concatenate(cat + [[0]]).astype(np.int32)     # last entry: a miss
        self._inst = np.concatenate(inst + [[0]]).astype(np.int32)
        self._miss = len(t_all)
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor(v_all.astype(np.float32)),
                                 o3d.core.Tensor(t_all.astype(np.uint32)))
        u, v = np.meshgrid(np.arange(width), np.arange(height))
        self._dx = ((u - self.K[0, 2]) / self.K[0, 0]).ravel().astype(np.float32)
        self._dy = ((v - self.K[1, 2]) / self.K[1, 1]).ravel().astype(np.float32)

    def _floor_colour(self, level: int, lo, hi) -> tuple[float, float, float]:
        cx, cy = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2
        for r in self.house.rooms_on(level):
            x0, y0, x1, y1 = r.bounds
            if x0 <= cx <= x1 and y0 <= cy <= y1:
                return FLOOR_COLOURS[r.type]
        return FLOOR_COLOURS["hallway"]   # doorway thresholds

    def rays(self, pose: np.ndarray) -> np.ndarray:
        """(H*W, 6) float32 rays of a camera-to-world pose; direction z-components are 1 in the
        camera frame, so the hit distance along a ray is the pixel's depth. (Written column by
        column: a (N, 3) @ (3, 3) matmul is many times slower.)"""
        pose = np.asarray(pose, np.float32)
        cols = [np.full(len(self._dx), v, np.float32) for v in pose[:3, 3]]
        for k in range(3):
            col = self._dx * pose[k, 0]
            col += self._dy * pose[k, 1]
            col += pose[k, 2]
            cols.append(col)
        return np.stack(cols, 1)

    def render(self, pose: np.ndarray, noise_seed: int | tuple[int, ...] | None = None) -> Rendered:
        hit = self.scene.cast_rays(o3d.core.Tensor.from_numpy(self.rays(pose)))
        return self.shade(hit, pose, noise_seed)

    def shade(self, hit: dict, pose: np.ndarray, noise_seed: int | tuple[int, ...] | None = None) -> Rendered:
        """Images from a `cast_rays` result. Shading is constant per triangle within a frame
        (a fixed light plus a headlight), so colour is one table lookup per pixel."""
        h, w = self.height, self.width
        t = hit["t_hit"].numpy()
        valid = np.isfinite(t)
        prim = np.minimum(hit["primitive_ids"].numpy(), self._miss)   # a miss is INVALID_ID = 2^32 - 1
        view = np.asarray(pose, np.float32)[:3, 2]
        n = self._normals
        shade = 0.35 + 0.4 * np.abs(n @ _LIGHT.astype(np.float32)) + 0.25 * np.abs(n @ view)
        table = np.zeros((self._miss + 1, 3), np.uint8)
        table[:-1] = np.clip(self._colour * shade[:, None] * 255 + 0.5, 0, 255)
        color = table[prim].reshape(h, w, 3)
        depth = np.where(valid, t, 0).astype(np.float32).reshape(h, w)
        if self.noise is not None:
            depth = self._noisy(depth, np.random.default_rng(noise_seed))
        return Rendered(color, depth, self._cat[prim].reshape(h, w), self._inst[prim].reshape(h, w))

    def _noisy(self, depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        n = self.noise
        sigma = n.sigma0 + n.sigma2 * np.maximum(depth - 0.4, 0) ** 2
        out = depth + rng.standard_normal(depth.shape).astype(np.float32) * sigma.astype(np.float32)
        b = n.hole_size
        blocks = rng.random((-(-depth.shape[0] // b), -(-depth.shape[1] // b))) < n.hole_fraction
        holes = np.kron(blocks, np.ones((b, b), bool))[: depth.shape[0], : depth.shape[1]]
        out[holes | (depth > n.max_range) | (depth <= 0)] = 0
        return out.astype(np.float32)
