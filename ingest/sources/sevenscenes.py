"""Microsoft 7-Scenes layout (format `7scenes`).

    <root>/camera-intrinsics.txt     3 x 3 (optional; default fx = fy = 585, cx = 320, cy = 240)
    <root>/gravity-direction.txt     unit gravity vector in the camera frame of the first frame
                                     (optional)
    frames in <root>, <root>/frames/ or <root>/seq-NN/ (all sequences share one world):
        frame-NNNNNN.color.{jpg,png}  640 x 480 RGB
        frame-NNNNNN.depth.png        uint16 millimetres, 0 and 65535 invalid
        frame-NNNNNN.pose.txt         4 x 4 camera-to-world, metres, camera x right y down z forward

Depth is not registered to colour (the dataset ships no depth-colour calibration): intrinsics and
poses are the depth camera's and the colour image is used pixel for pixel as it is, so colours
are off by a few pixels near depth edges (`meta["depth_registered_to_color"] = False`).

The 7-Scenes world (KinectFusion's) is not z up. With `up="gravity"` (the default when
`gravity-direction.txt` exists) the world is rotated by the smallest rotation that takes the
measured gravity, carried into the world by the first frame's pose, to -z; the origin stays.
Without the file the default is `up="-y"`: the world is the first camera's frame (y down), which
is level only if that camera was. Any axis name ("z", "-y", ...) may be given instead.
"""
from __future__ import annotations

import logging
import re
from pathlib import Path

import numpy as np

from herodb.errors import InvalidArgument

from . import register
from .geometry import check_pose, up_to_z
from .images import read_depth
from .sequence import FrameFiles, FrameSequence, read_matrix_txt, read_pose_txt

FORMAT = "7scenes"
DEFAULT_INTRINSICS = np.array([[585.0, 0.0, 320.0], [0.0, 585.0, 240.0], [0.0, 0.0, 1.0]])
DEPTH_SCALE = 1000.0            # stored units (mm) per metre
INVALID_DEPTH = (0, 65535)
_COLOR = re.compile(r"^(frame-\d+)\.color\.(jpg|png)$")

log = logging.getLogger(__name__)


def _frame_dirs(root: Path) -> list[Path]:
    if not root.is_dir():
        return []
    candidates = [root, root / "frames", *sorted(root.glob("seq-*"))]
    return [d for d in candidates if d.is_dir() and any(d.glob("frame-*.color.*"))]


def detect(path: Path) -> bool:
    return bool(_frame_dirs(path))


def _frame_files(root: Path) -> list[FrameFiles]:
    dirs = _frame_dirs(root)
    files = []
    for d in dirs:
        prefix = f"{d.name}/" if len(dirs) > 1 else ""
        for p in sorted(d.iterdir()):
            m = _COLOR.match(p.name)
            if m:
                stem = m.group(1)
                files.append(FrameFiles(name=prefix + stem, color=p,
                                        depth=d / f"{stem}.depth.png",
                                        pose=d / f"{stem}.pose.txt"))
    return files


def _world(root: Path, first: FrameFiles, up: str | None) -> tuple[np.ndarray, str]:
    gravity_file = root / "gravity-direction.txt"
    if up is None:
        up = "gravity" if gravity_file.is_file() else "-y"
        if up == "-y":
            log.warning("%s: no gravity-direction.txt; assuming the first camera was level", root)
    if up != "gravity":
        return up_to_z(up), up
    g = read_matrix_txt(gravity_file, "gravity").ravel()
    if g.shape != (3,) or not np.isfinite(g).all() or np.linalg.norm(g) < 1e-6:
        raise InvalidArgument(f"gravity must be a non-zero 3-vector, got {g.tolist()}",
                              path=str(gravity_file), field="gravity")
    first_pose = check_pose(read_pose_txt(first.pose), str(first.pose))
    down = first_pose[:3, :3] @ (g / np.linalg.norm(g))
    return up_to_z(-down), "gravity"


def open_7scenes(path: Path, *, up: str | None = None, stride: int = 1,
                 max_frames: int | None = None, max_skip_fraction: float = 0.2) -> FrameSequence:
    root = Path(path)
    files = _frame_files(root)
    if not files:
        raise InvalidArgument("no frame-NNNNNN.color.{jpg,png} files in the folder, frames/ or "
                              "seq-*/", path=str(root))
    k_file = root / "camera-intrinsics.txt"
    if k_file.is_file():
        intrinsics, k_source = read_matrix_txt(k_file, "intrinsics"), str(k_file)
    else:
        intrinsics, k_source = DEFAULT_INTRINSICS, "7-Scenes default (fx = fy = 585)"
    world, up_used = _world(root, files[0], up)
    return FrameSequence(
        FORMAT, root, files, intrinsics=intrinsics, intrinsics_source=k_source,
        read_depth=lambda p: read_depth(p, DEPTH_SCALE, INVALID_DEPTH), world=world,
        meta={"dataset": "Microsoft 7-Scenes", "depth_scale": DEPTH_SCALE,
              "depth_registered_to_color": False, "up": up_used},
        stride=stride, max_frames=max_frames, max_skip_fraction=max_skip_fraction)


register(FORMAT, detect, open_7scenes)
