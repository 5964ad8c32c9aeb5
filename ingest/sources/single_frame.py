"""Single RGB-D frames without poses (format `rgbd-frame`): TUM, NYU Depth v2 (raw) and SUN RGB-D.

`path` is a colour image named `<PREFIX>_color.<ext>` (its depth is `<PREFIX>_depth.<ext>` beside
it), or a folder of such pairs (one frame each). The dataset, which decides how depth is decoded
and the default intrinsics, is `dataset=` ("tum", "nyu", "sun") or else the prefix
(`TUM_color.png` -> tum). Each frame's pose is the identity: the world is that camera's own
frame (x right, y down, z forward), not z up (`meta["world"] = "camera"`).

    tum  depth uint16 / 5000 m, 0 invalid; registered to colour; TUM default intrinsics
         fx = fy = 525, cx = 319.5, cy = 239.5.
    nyu  raw Kinect disparity in a 16-bit PGM whose bytes are little-endian (against the PGM
         standard, as the NYU toolbox's swapbytes shows); depth = 351.3 / (1092.5 - disparity),
         2047 and depths outside (0, 10] m invalid. Not registered to colour: the intrinsics are
         the NYU toolbox's depth camera calibration (fx 582.62, fy 582.69, cx 313.04, cy 238.44).
    sun  uint16 millimetres rotated right by 3 bits (SUN RGB-D toolbox), over 10 m invalid;
         registered to colour. SUN ships per-image intrinsics; without them the PrimeSense
         default (fx = fy = 525, cx = 319.5, cy = 239.5) is assumed.
`intrinsics=` (3 x 3) overrides the default for every frame.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from herodb.errors import InvalidArgument

from . import register
from .images import read_depth, read_depth_raw
from .sequence import FrameFiles, FrameSequence

FORMAT = "rgbd-frame"
_COLOR = re.compile(r"^(?P<prefix>.+)_colou?r\.(png|jpe?g|ppm|bmp)$", re.IGNORECASE)
NYU_MAX_DISPARITY = 2047
MAX_DEPTH = 10.0


def read_nyu_depth(path: Path) -> np.ndarray:
    raw = read_depth_raw(path).astype(np.uint16)
    if raw.max() > NYU_MAX_DISPARITY:        # the bytes were little-endian
        raw = raw.byteswap()
    if raw.max() > NYU_MAX_DISPARITY:
        raise InvalidArgument(f"values up to {raw.max()} are not 11-bit Kinect disparities",
                              path=str(path), field="depth")
    depth = np.float32(351.3) / (np.float32(1092.5) - raw.astype(np.float32))
    depth[(raw == NYU_MAX_DISPARITY) | (depth <= 0) | (depth > MAX_DEPTH)] = 0
    return depth


def read_sun_depth(path: Path) -> np.ndarray:
    raw = read_depth_raw(path).astype(np.uint16)
    depth = ((raw >> 3) | (raw << 13)).astype(np.float32) / np.float32(1000)
    depth[depth > MAX_DEPTH] = 0
    return depth


@dataclass(frozen=True)
class Dataset:
    name: str
    intrinsics: np.ndarray
    read_depth: Callable[[Path], np.ndarray]
    registered: bool
    intrinsics_note: str


_PRIMESENSE = np.array([[525.0, 0.0, 319.5], [0.0, 525.0, 239.5], [0.0, 0.0, 1.0]])
DATASETS = {
    "tum": Dataset("TUM RGB-D", _PRIMESENSE, lambda p: read_depth(p, 5000.0), True,
                   "TUM default"),
    "nyu": Dataset("NYU Depth v2 (raw)",
                   np.array([[582.62448167737955, 0.0, 313.04475870804731],
                             [0.0, 582.69103270988637, 238.44389626620386], [0.0, 0.0, 1.0]]),
                   read_nyu_depth, False, "NYU toolbox depth camera calibration"),
    "sun": Dataset("SUN RGB-D", _PRIMESENSE, read_sun_depth, True,
                   "PrimeSense default (SUN per-image intrinsics not given)"),
}


def _pairs(path: Path) -> list[tuple[Path, Path]]:
    """(colour, depth) pairs at `path`: a colour file with its depth partner, or every such pair
    in a folder."""
    colors = sorted(path.iterdir()) if path.is_dir() else [path]
    pairs = []
    for c in colors:
        m = _COLOR.match(c.name)
        if m and c.is_file():
            depth = sorted(c.parent.glob(f"{m['prefix']}_depth.*"))
            if depth:
                pairs.append((c, depth[0]))
    return pairs


def detect(path: Path) -> bool:
    return path.exists() and bool(_pairs(path))


def _dataset(color: Path, dataset: str | None) -> Dataset:
    key = (dataset or _COLOR.match(color.name)["prefix"]).lower()
    if key not in DATASETS:
        raise InvalidArgument(f"cannot tell the dataset of {color.name}; pass dataset= one of "
                              f"{', '.join(DATASETS)}", path=str(color), field="dataset")
    return DATASETS[key]


def open_rgbd_frame(path: Path, *, dataset: str | None = None, intrinsics=None, stride: int = 1,
                    max_frames: int | None = None,
                    max_skip_fraction: float = 0.2) -> FrameSequence:
    root = Path(path)
    pairs = _pairs(root)
    if not pairs:
        raise InvalidArgument("no <PREFIX>_color.<ext> image with a <PREFIX>_depth.<ext> partner",
                              path=str(root))
    kinds = {c: _dataset(c, dataset) for c, _ in pairs}
    by_depth = {d: kinds[c] for c, d in pairs}
    override = None if intrinsics is None else np.asarray(intrinsics, dtype=np.float64)
    files = [FrameFiles(name=c.stem, color=c, depth=d, pose=np.eye(4),
                        intrinsics=kinds[c].intrinsics if override is None else override)
             for c, d in pairs]
    return FrameSequence(
        FORMAT, root, files, intrinsics=None, intrinsics_source="per frame",
        read_depth=lambda p: by_depth[p].read_depth(p), uniform_size=False,
        meta={"world": "camera", "pose": "identity (no pose in the source)",
              "frames": {c.stem: {"dataset": k.name, "depth_registered_to_color": k.registered,
                                  "intrinsics": ("intrinsics=" if override is not None
                                                 else k.intrinsics_note)}
                         for c, k in kinds.items()}},
        stride=stride, max_frames=max_frames, max_skip_fraction=max_skip_fraction)


register(FORMAT, detect, open_rgbd_frame)
