"""Any posed RGB-D capture described by a manifest JSON (format `manifest`); the schema is in
`docs/sources.md`. `path` is the JSON file or a folder holding `manifest.json`; file names in it
are relative to the JSON's folder."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from herodb.errors import InvalidArgument

from . import register
from .geometry import up_to_z
from .images import read_depth
from .sequence import FrameFiles, FrameSequence

FORMAT = "manifest"
MANIFEST = "manifest.json"


def _manifest_file(path: Path) -> Path:
    return path / MANIFEST if path.is_dir() else path


def detect(path: Path) -> bool:
    p = _manifest_file(path)
    if not (p.is_file() and p.suffix == ".json"):
        return False
    try:
        return isinstance(json.loads(p.read_text()).get("frames"), list)
    except (ValueError, AttributeError, UnicodeDecodeError, RecursionError):
        return False


def _intrinsics(value: Any, where: Path, field: str) -> np.ndarray:
    if isinstance(value, dict):
        try:
            return np.array([[value["fx"], 0.0, value["cx"]], [0.0, value["fy"], value["cy"]],
                             [0.0, 0.0, 1.0]], dtype=np.float64)
        except KeyError as e:
            raise InvalidArgument(f"intrinsics need fx, fy, cx, cy; {e} is missing",
                                  path=str(where), field=field) from None
        except (TypeError, ValueError):
            raise InvalidArgument("intrinsics fx, fy, cx, cy must be numbers", path=str(where),
                                  field=field) from None
    try:
        return np.array(value, dtype=np.float64).reshape(3, 3)
    except (TypeError, ValueError):
        raise InvalidArgument("intrinsics must be {fx, fy, cx, cy} or a 3 x 3 matrix",
                              path=str(where), field=field) from None


def _pose(value: Any, where: Path, field: str) -> np.ndarray:
    try:
        return np.array(value, dtype=np.float64).reshape(4, 4)
    except (TypeError, ValueError):
        raise InvalidArgument("pose must be 16 numbers (row-major) or a 4 x 4 matrix",
                              path=str(where), field=field) from None


def _frame(entry: Any, i: int, base: Path, where: Path) -> FrameFiles:
    field = f"frames[{i}]"
    if not isinstance(entry, dict):
        raise InvalidArgument("each frame must be an object", path=str(where), field=field)
    for key in ("color", "depth"):
        if not isinstance(entry.get(key), str):
            raise InvalidArgument(f"missing file name {key!r}", path=str(where),
                                  field=f"{field}.{key}")
    if "pose" in entry:
        pose, pose_where = _pose(entry["pose"], where, f"{field}.pose"), f"{where} {field}.pose"
    elif isinstance(entry.get("pose_file"), str):
        pose, pose_where = base / entry["pose_file"], ""
    else:
        raise InvalidArgument("needs 'pose' (4 x 4) or 'pose_file'", path=str(where), field=field)
    k = entry.get("intrinsics")
    timestamp = entry.get("timestamp")
    if timestamp is not None and not isinstance(timestamp, (int, float)):
        raise InvalidArgument("timestamp must be a number", path=str(where),
                              field=f"{field}.timestamp")
    return FrameFiles(name=entry.get("name") or Path(entry["color"]).stem,
                      color=base / entry["color"], depth=base / entry["depth"], pose=pose,
                      timestamp=None if timestamp is None else float(timestamp),
                      intrinsics=None if k is None else _intrinsics(k, where,
                                                                    f"{field}.intrinsics"),
                      pose_where=pose_where)


def _choice(spec: dict, key: str, allowed: tuple[str, ...], default: str, where: Path) -> str:
    value = spec.get(key, default)
    if value not in allowed:
        raise InvalidArgument(f"must be one of {', '.join(allowed)}, got {value!r}",
                              path=str(where), field=f"pose.{key}")
    return value


def open_manifest(path: Path, *, stride: int = 1, max_frames: int | None = None,
                  max_skip_fraction: float = 0.2) -> FrameSequence:
    where = _manifest_file(Path(path))
    if not where.is_file():
        raise InvalidArgument("file is missing", path=str(where))
    try:
        spec = json.loads(where.read_text())
    except (ValueError, UnicodeDecodeError, RecursionError) as e:
        raise InvalidArgument(f"not valid JSON: {e}", path=str(where)) from None
    if not isinstance(spec, dict) or not isinstance(spec.get("frames"), list):
        raise InvalidArgument("needs a 'frames' list", path=str(where), field="frames")
    base = where.parent
    files = [_frame(e, i, base, where) for i, e in enumerate(spec["frames"])]
    intrinsics = (None if spec.get("intrinsics") is None
                  else _intrinsics(spec["intrinsics"], where, "intrinsics"))
    if intrinsics is None and any(f.intrinsics is None for f in files):
        raise InvalidArgument("no top-level intrinsics and not every frame has its own",
                              path=str(where), field="intrinsics")
    pose_spec = spec.get("pose", {})
    if not isinstance(pose_spec, dict):
        raise InvalidArgument("must be an object", path=str(where), field="pose")
    direction = _choice(pose_spec, "direction", ("c2w", "w2c"), "c2w", where)
    axes = _choice(pose_spec, "axes", ("opencv", "opengl"), "opencv", where)
    up = _choice(pose_spec, "up", ("x", "y", "z", "-x", "-y", "-z", "y-up", "z-up"), "z", where)
    up = up.removesuffix("-up")
    scale = spec.get("depth_scale", 1000.0)
    invalid = spec.get("depth_invalid", [0])
    if not isinstance(scale, (int, float)) or not scale > 0:
        raise InvalidArgument(f"must be a positive number, got {scale!r}", path=str(where),
                              field="depth_scale")
    if not (isinstance(invalid, list) and all(isinstance(v, int) for v in invalid)):
        raise InvalidArgument("must be a list of integers", path=str(where),
                              field="depth_invalid")
    return FrameSequence(
        FORMAT, where, files, intrinsics=intrinsics, intrinsics_source=f"{where} intrinsics",
        read_depth=lambda p: read_depth(p, scale, tuple(invalid)), direction=direction,
        axes=axes, world=up_to_z(up),
        meta={"manifest": str(where), "depth_scale": scale, "up": up,
              **{k: spec[k] for k in ("name", "description") if k in spec}},
        stride=stride, max_frames=max_frames, max_skip_fraction=max_skip_fraction)


register(FORMAT, detect, open_manifest)
