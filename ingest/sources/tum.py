"""TUM RGB-D sequences (format `tum`).

    <root>/rgb.txt            "timestamp filename" per line ('#' comments)
    <root>/depth.txt          same, depth PNGs: uint16, 5000 units per metre, 0 invalid
    <root>/groundtruth.txt    "timestamp tx ty tz qx qy qz qw": camera-to-world of the colour
                              camera's optical centre (OpenCV axes), motion-capture world, z up

Association follows TUM's `associate.py`: colour and depth stamps are paired greedily by smallest
time difference, each stamp used once, pairs further apart than `max_difference` seconds
(default 0.02) dropped; each pair takes the ground-truth pose nearest to its colour stamp within
`max_pose_difference` (default `max_difference`). Colour frames left without depth or pose are
not frames of the source; they are counted in `meta["unmatched"]` and logged. Depth is
registered to colour by the TUM recording, so the intrinsics (default: TUM's documented
fx = fy = 525, cx = 319.5, cy = 239.5; pass `intrinsics=` for a calibrated 3 x 3) hold for both.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from herodb.errors import InvalidArgument

from . import register
from .images import read_depth
from .sequence import FrameFiles, FrameSequence

FORMAT = "tum"
DEFAULT_INTRINSICS = np.array([[525.0, 0.0, 319.5], [0.0, 525.0, 239.5], [0.0, 0.0, 1.0]])
DEPTH_SCALE = 5000.0

log = logging.getLogger(__name__)


def detect(path: Path) -> bool:
    return path.is_dir() and (path / "rgb.txt").is_file() and (path / "depth.txt").is_file()


def read_list(path: Path, n_values: int) -> tuple[np.ndarray, list[list[str]], list[int]]:
    """Timestamps, the remaining fields and the line numbers of a TUM list file."""
    if not path.is_file():
        raise InvalidArgument("file is missing", path=str(path))
    stamps, rest, lines = [], [], []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        parts = line.split()
        if not parts or parts[0].startswith("#"):
            continue
        if len(parts) != n_values + 1:
            raise InvalidArgument(f"line {number}: expected a timestamp and {n_values} values, "
                                  f"got {line!r}", path=str(path), field="line")
        try:
            stamps.append(float(parts[0]))
        except ValueError:
            raise InvalidArgument(f"line {number}: timestamp {parts[0]!r} is not a number",
                                  path=str(path), field="timestamp") from None
        rest.append(parts[1:])
        lines.append(number)
    return np.array(stamps, dtype=np.float64), rest, lines


def associate(a: np.ndarray, b: np.ndarray, max_difference: float) -> list[tuple[int, int]]:
    """Index pairs (i, j), each i and each j at most once, chosen greedily by smallest
    |a[i] - b[j]| below `max_difference`; sorted by i."""
    order = np.argsort(b)
    bs = b[order]
    lo = np.searchsorted(bs, a - max_difference, side="left")
    hi = np.searchsorted(bs, a + max_difference, side="right")
    candidates = [(abs(a[i] - bs[k]), i, int(order[k]))
                  for i in range(len(a)) for k in range(lo[i], hi[i])
                  if abs(a[i] - bs[k]) < max_difference]
    used_a, used_b, pairs = set(), set(), []
    for _, i, j in sorted(candidates):
        if i not in used_a and j not in used_b:
            used_a.add(i)
            used_b.add(j)
            pairs.append((i, j))
    return sorted(pairs)


def nearest(a: np.ndarray, b: np.ndarray, max_difference: float) -> np.ndarray:
    """For each a[i], the index of the nearest b within `max_difference`, or -1."""
    if len(b) == 0:
        return np.full(len(a), -1)
    order = np.argsort(b)
    bs = b[order]
    k = np.searchsorted(bs, a)
    left, right = np.clip(k - 1, 0, len(bs) - 1), np.clip(k, 0, len(bs) - 1)
    pick = np.where(np.abs(a - bs[left]) <= np.abs(a - bs[right]), left, right)
    return np.where(np.abs(a - bs[pick]) <= max_difference, order[pick], -1)


def quaternion_pose(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """4 x 4 pose from translation and quaternion (x, y, z, w). A quaternion within 1% of unit
    norm is normalised; any other gives a non-rigid matrix, which `check_pose` rejects."""
    n = np.linalg.norm(q)
    if np.isfinite(n) and abs(n - 1) < 1e-2:
        q = q / n
    x, y, z, w = q
    pose = np.eye(4)
    pose[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    pose[:3, 3] = t
    return pose


def _parse_floats(values: list[str], path: Path, line: int) -> np.ndarray:
    try:
        return np.array([float(v) for v in values])
    except ValueError:
        raise InvalidArgument(f"line {line}: pose values {values} are not numbers",
                              path=str(path), field="pose") from None


def open_tum(path: Path, *, max_difference: float = 0.02,
             max_pose_difference: float | None = None, intrinsics=None,
             depth_scale: float = DEPTH_SCALE, stride: int = 1, max_frames: int | None = None,
             max_skip_fraction: float = 0.2) -> FrameSequence:
    root = Path(path)
    if not max_difference > 0:
        raise InvalidArgument(f"max_difference must be positive, got {max_difference!r}",
                              field="max_difference")
    max_pose_difference = max_difference if max_pose_difference is None else max_pose_difference
    rgb_t, rgb_f, _ = read_list(root / "rgb.txt", 1)
    depth_t, depth_f, _ = read_list(root / "depth.txt", 1)
    gt_file = root / "groundtruth.txt"
    if not gt_file.is_file():
        raise InvalidArgument("file is missing: a TUM sequence needs ground-truth poses",
                              path=str(gt_file))
    gt_t, gt_v, gt_lines = read_list(gt_file, 7)
    pairs = associate(rgb_t, depth_t, max_difference)
    pose_of = nearest(rgb_t[[i for i, _ in pairs]], gt_t, max_pose_difference)
    files = []
    for (i, j), g in zip(pairs, pose_of):
        if g < 0:
            continue
        v = _parse_floats(gt_v[g], gt_file, gt_lines[g])
        files.append(FrameFiles(
            name=Path(rgb_f[i][0]).stem, color=root / rgb_f[i][0], depth=root / depth_f[j][0],
            pose=quaternion_pose(v[:3], v[3:]), timestamp=float(rgb_t[i]),
            pose_where=f"{gt_file} line {gt_lines[g]}"))
    unmatched = {"rgb_without_depth": len(rgb_t) - len(pairs),
                 "rgb_without_pose": int((pose_of < 0).sum())}
    if not files:
        raise InvalidArgument(f"no colour frame has a depth frame within {max_difference} s and a "
                              f"pose within {max_pose_difference} s ({unmatched})", path=str(root))
    if any(unmatched.values()):
        log.info("%s: colour frames left out by association: %s", root, unmatched)
    k = DEFAULT_INTRINSICS if intrinsics is None else np.asarray(intrinsics, dtype=np.float64)
    return FrameSequence(
        FORMAT, root, files, intrinsics=k,
        intrinsics_source="TUM default (fx = fy = 525)" if intrinsics is None else "intrinsics=",
        read_depth=lambda p: read_depth(p, depth_scale),
        meta={"dataset": "TUM RGB-D", "depth_scale": depth_scale, "max_difference": max_difference,
              "max_pose_difference": max_pose_difference, "unmatched": unmatched,
              "depth_registered_to_color": True, "up": "z"},
        stride=stride, max_frames=max_frames, max_skip_fraction=max_skip_fraction)


register(FORMAT, detect, open_tum)
