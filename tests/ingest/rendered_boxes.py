"""Posed RGB-D frames of boxes standing on a floor, ray-cast with open3d, with per-pixel
semantic and instance ids: a hand-checkable scene for the view-based object path."""
from __future__ import annotations

import numpy as np
import open3d as o3d

from ingest.sources.base import Frame

FLOOR = ((-2.0, -2.0, -0.02), (2.0, 2.0, 0.0))


def box_mesh(lo, hi) -> o3d.t.geometry.TriangleMesh:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    m = o3d.geometry.TriangleMesh.create_box(*(hi - lo))
    m.translate(lo)
    return o3d.t.geometry.TriangleMesh.from_legacy(m)


def look_at(eye, target) -> np.ndarray:
    """4 x 4 camera-to-world pose of an OpenCV camera (x right, y down, z forward), world z up."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, y, z], axis=1)
    pose[:3, 3] = eye
    return pose


def render(boxes: list[tuple[tuple, tuple, tuple[int, int, int]]], n_views: int = 8,
           width: int = 160, height: int = 120, radius: float = 2.6, seed: int = 0) -> list[Frame]:
    """Frames on a circle around the origin at 1.5 m looking at the scene centre. `boxes` are
    (min corner, max corner, RGB); semantic id = 1 floor, 2 + k box k; instance id = semantic."""
    rng = np.random.default_rng(seed)
    scene = o3d.t.geometry.RaycastingScene()
    colors = [np.array([150, 150, 150])]
    scene.add_triangles(box_mesh(*FLOOR))
    for lo, hi, rgb in boxes:
        scene.add_triangles(box_mesh(lo, hi))
        colors.append(np.array(rgb))
    colors = np.array(colors, dtype=np.float64)
    f = 0.9 * width
    k = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1]])
    frames = []
    for i in range(n_views):
        a = 2 * np.pi * i / n_views
        pose = look_at([radius * np.cos(a), radius * np.sin(a), 1.5], [0.0, 0.0, 0.2])
        rays = scene.create_rays_pinhole(o3d.core.Tensor(k), o3d.core.Tensor(np.linalg.inv(pose)),
                                         width, height)
        hit = scene.cast_rays(rays)
        t = hit["t_hit"].numpy()
        r = rays.numpy()
        ok = np.isfinite(t)
        pts = r[..., :3] + r[..., 3:] * np.where(ok, t, 0)[..., None]
        depth = np.where(ok, (pts - pose[:3, 3]) @ pose[:3, 2], 0).astype(np.float32)
        gid = np.where(ok, hit["geometry_ids"].numpy().astype(np.int64), -1)
        normal = hit["primitive_normals"].numpy()
        shade = 0.9 + 0.1 * np.abs(normal @ np.array([0.3, 0.5, 0.8]))   # mild Lambert
        rgb = colors[np.maximum(gid, 0)] * shade[..., None] + rng.normal(0, 3, (height, width, 3))
        rgb = np.where(ok[..., None], rgb, 0)
        ids = np.where(ok, gid + 1, 0).astype(np.int32)
        frames.append(Frame(index=i, color=np.clip(rgb, 0, 255).astype(np.uint8), depth=depth,
                            intrinsics=k, pose=pose, name=f"view{i}", labels=ids, instances=ids))
    return frames
