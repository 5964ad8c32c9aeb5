"""Open3D reconstruction-system layout (format `open3d`).

    <root>/image/*.{jpg,png}   (or color/) colour, sorted by name
    <root>/depth/*.png         uint16, `depth_scale` units per metre (default 1000), 0 invalid;
                               registered to colour (same size), same file stem as its colour
    <root>/*.log or <root>/scene/*.log
                               trajectory: per frame a line "id id n" then 4 rows of the 4 x 4
                               camera-to-world pose (OpenCV axes); `id` indexes the sorted images
    <root>/camera_intrinsic.json  optional Open3D PinholeCameraIntrinsic (width, height,
                               column-major intrinsic_matrix); default the PrimeSense intrinsics
                               (640 x 480, fx = fy = 525, cx = 319.5, cy = 239.5)

The world of an Open3D trajectory is the first camera's frame (y down), so the default
`up="-y"` makes it z up by assuming that camera was level; pass `up="z"` (or another axis) when
the trajectory was aligned otherwise.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from herodb.errors import InvalidArgument

from . import register
from .geometry import up_to_z
from .images import read_depth
from .sequence import FrameFiles, FrameSequence

FORMAT = "open3d"
PRIMESENSE = np.array([[525.0, 0.0, 319.5], [0.0, 525.0, 239.5], [0.0, 0.0, 1.0]])
_IMAGES = (".jpg", ".jpeg", ".png")


def _color_dir(root: Path) -> Path | None:
    return next((root / d for d in ("image", "color") if (root / d).is_dir()), None)


def _log_file(root: Path) -> Path | None:
    logs = sorted(root.glob("*.log")) + sorted(root.glob("scene/*.log"))
    return logs[0] if logs else None


def detect(path: Path) -> bool:
    return (path.is_dir() and _color_dir(path) is not None and (path / "depth").is_dir()
            and not (path / "pose").is_dir() and _log_file(path) is not None)


def read_log(path: Path) -> dict[int, tuple[np.ndarray, int]]:
    """Frame id -> (4 x 4 pose, line number of its header) of an Open3D/Redwood .log file."""
    lines = [(n, line.split()) for n, line in enumerate(path.read_text().splitlines(), start=1)
             if line.strip()]
    if len(lines) % 5:
        raise InvalidArgument(f"{len(lines)} non-empty lines is not a multiple of 5 (a header "
                              f"line and 4 matrix rows per frame)", path=str(path), field="log")
    poses = {}
    for k in range(0, len(lines), 5):
        number, header = lines[k]
        try:
            frame_id = int(header[0])
            rows = [[float(v) for v in lines[k + r][1]] for r in range(1, 5)]
        except (ValueError, IndexError):
            raise InvalidArgument(f"line {number}: malformed trajectory entry", path=str(path),
                                  field="log") from None
        if any(len(r) != 4 for r in rows):
            raise InvalidArgument(f"line {number}: pose rows must have 4 numbers",
                                  path=str(path), field="pose")
        poses[frame_id] = (np.array(rows), number)
    return poses


def read_intrinsic_json(path: Path) -> np.ndarray:
    try:
        data = json.loads(path.read_text())
        k = np.array(data["intrinsic_matrix"], dtype=np.float64).reshape(3, 3).T
    except (ValueError, KeyError, TypeError, RecursionError) as e:
        raise InvalidArgument(f"not an Open3D camera intrinsic: {e}", path=str(path),
                              field="intrinsic_matrix") from None
    return k


def open_open3d(path: Path, *, depth_scale: float = 1000.0, up: str = "-y", stride: int = 1,
                max_frames: int | None = None, max_skip_fraction: float = 0.2) -> FrameSequence:
    root = Path(path)
    color_dir, log = _color_dir(root), _log_file(root)
    if color_dir is None or log is None or not (root / "depth").is_dir():
        raise InvalidArgument("an Open3D layout needs image/ (or color/), depth/ and a .log "
                              "trajectory", path=str(root))
    colors = sorted(p for p in color_dir.iterdir() if p.suffix.lower() in _IMAGES)
    depths = {p.stem: p for p in (root / "depth").glob("*.png")}
    poses = read_log(log)
    missing = [i for i in range(len(colors)) if i not in poses]
    if missing:
        raise InvalidArgument(f"no pose for {len(missing)} images (first: {colors[missing[0]]})",
                              path=str(log), field="pose")
    files = [FrameFiles(name=c.stem, color=c,
                        depth=depths.get(c.stem, root / "depth" / f"{c.stem}.png"),
                        pose=poses[i][0], pose_where=f"{log} line {poses[i][1]}")
             for i, c in enumerate(colors)]
    k_file = root / "camera_intrinsic.json"
    intrinsics, k_source = ((read_intrinsic_json(k_file), str(k_file)) if k_file.is_file()
                            else (PRIMESENSE, "PrimeSense default (fx = fy = 525)"))
    return FrameSequence(
        FORMAT, root, files, intrinsics=intrinsics, intrinsics_source=k_source,
        read_depth=lambda p: read_depth(p, depth_scale), world=up_to_z(up),
        meta={"dataset": "Open3D layout", "depth_scale": depth_scale, "trajectory": str(log),
              "up": up, "depth_registered_to_color": True},
        stride=stride, max_frames=max_frames, max_skip_fraction=max_skip_fraction)


register(FORMAT, detect, open_open3d)
