"""Reconstructed point clouds (format `pointcloud`): a `.ply` whose vertices have x, y, z, red,
green, blue (uchar 0-255, or float 0-1) or a `.npy` N x 6 array (x y z in metres, r g b 0-255).
The world is taken as z up; `up="y"` (or any axis name) rotates a cloud whose up is another axis.
PLYs with per-vertex labels belong to `scannet-pointcloud`."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

import numpy as np

from herodb.errors import FailedPrecondition, InvalidArgument

from . import register
from .base import Frame, NavGraphData, PointCloud, SkippedFrame
from .geometry import up_to_z
from .ply import read_ply_vertices, vertex_properties

FORMAT = "pointcloud"
LABEL_FIELDS = ("label", "semantic", "instance", "objectId")


class PointCloudSource:
    """A `Source` holding one point cloud and no frames."""

    def __init__(self, format: str, path: Path, cloud: PointCloud, meta: dict[str, Any]) -> None:
        self.format, self.path, self.meta = format, str(path), meta
        self.skipped: list[SkippedFrame] = []
        self._cloud = cloud

    def frames(self) -> Iterator[Frame]:
        raise FailedPrecondition(f"a {self.format} source is a point cloud; it has no frames")

    def __len__(self) -> int:
        return 0

    def point_cloud(self) -> PointCloud:
        return self._cloud

    def nav_graph(self) -> NavGraphData:
        raise FailedPrecondition(f"a {self.format} source has no navigation graph")


def check_cloud(xyz: np.ndarray, rgb: np.ndarray, path: Path, *,
                unit_float: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """xyz as N x 3 float64 (finite) and rgb as N x 3 uint8; with `unit_float`, float colours
    are 0-1 and scaled by 255."""
    xyz = np.asarray(xyz, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(xyz).all(axis=1))
    if bad.size:
        raise InvalidArgument(f"{bad.size} points have NaN or infinite coordinates",
                              path=str(path), row=int(bad[0]), field="xyz")
    rgb = np.asarray(rgb)
    if rgb.dtype.kind == "f":
        if not np.isfinite(rgb).all():
            raise InvalidArgument("colours have NaN entries", path=str(path), field="rgb")
        if unit_float:
            rgb = rgb * 255.0
        rgb = np.rint(rgb)
    if rgb.size and (rgb.min() < 0 or rgb.max() > 255):
        raise InvalidArgument(f"colours must lie in 0..255, got {rgb.min()}..{rgb.max()}",
                              path=str(path), field="rgb")
    return xyz, rgb.astype(np.uint8)


def read_npy_cloud(path: Path) -> np.ndarray:
    try:
        a = np.load(path)
    except (OSError, ValueError) as e:
        raise InvalidArgument(f"unreadable array: {e}", path=str(path)) from None
    if a.ndim != 2 or a.shape[1] != 6:
        raise InvalidArgument(f"expected an N x 6 array (x y z r g b), got shape {a.shape}",
                              path=str(path), field="shape")
    return a


def ply_xyz_rgb(vertices: dict[str, np.ndarray], path: Path) -> tuple[np.ndarray, np.ndarray]:
    missing = [k for k in ("x", "y", "z", "red", "green", "blue") if k not in vertices]
    if missing:
        raise InvalidArgument(f"vertex properties {missing} are missing (have "
                              f"{sorted(vertices)})", path=str(path), field=missing[0])
    xyz = np.stack([vertices[k] for k in "xyz"], axis=1)
    rgb = np.stack([vertices[k] for k in ("red", "green", "blue")], axis=1)
    return check_cloud(xyz, rgb, path, unit_float=rgb.dtype.kind == "f")


def detect(path: Path) -> bool:
    if path.is_file() and path.suffix == ".ply":
        return not set(LABEL_FIELDS) & set(vertex_properties(path))
    return path.is_file() and path.suffix == ".npy" and not path.name.endswith("_vert_all.npy")


def open_pointcloud(path: Path, *, up: str = "z") -> PointCloudSource:
    p = Path(path)
    if p.suffix == ".ply":
        xyz, rgb = ply_xyz_rgb(read_ply_vertices(p), p)
    elif p.suffix == ".npy":
        if not p.is_file():
            raise InvalidArgument("file is missing", path=str(p))
        a = read_npy_cloud(p)
        xyz, rgb = check_cloud(a[:, :3], a[:, 3:], p)
    else:
        raise InvalidArgument("a point cloud must be a .ply or an N x 6 .npy", path=str(p))
    xyz = xyz @ up_to_z(up)[:3, :3].T
    return PointCloudSource(FORMAT, p, PointCloud(xyz=xyz, rgb=rgb),
                            {"n_points": len(xyz), "up": up})


register(FORMAT, detect, open_pointcloud)
