"""Decoding colour and depth files into the arrays of `base.Frame`, with errors that name the
file. Depth always comes out as float32 metres with 0 where invalid."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from herodb.errors import InvalidArgument


def _open(path: Path, field: str) -> Image.Image:
    if not path.is_file():
        raise InvalidArgument("file is missing", path=str(path), field=field)
    try:
        img = Image.open(path)
        img.load()
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as e:
        raise InvalidArgument(f"unreadable image: {e}", path=str(path), field=field) from None
    return img


def read_color(path: Path, size: tuple[int, int] | None = None) -> np.ndarray:
    """H x W x 3 uint8 RGB (grey and RGBA images are converted). With `size` = (width, height)
    the image is resized to it (bilinear)."""
    img = _open(path, "color")
    if img.mode != "RGB":
        if img.mode.startswith("I"):
            raise InvalidArgument(f"colour image has a {img.mode} (integer/depth) pixel format",
                                  path=str(path), field="color")
        img = img.convert("RGB")
    if size is not None and img.size != size:
        img = img.resize(size, Image.BILINEAR)
    return np.asarray(img)


def read_depth_raw(path: Path) -> np.ndarray:
    """The stored integer (or float) depth values of a single-channel image or `.npy` array."""
    if path.suffix == ".npy":
        if not path.is_file():
            raise InvalidArgument("file is missing", path=str(path), field="depth")
        try:
            a = np.load(path)
        except (OSError, ValueError) as e:
            raise InvalidArgument(f"unreadable depth array: {e}", path=str(path),
                                  field="depth") from None
    else:
        a = np.asarray(_open(path, "depth"))
    if a.ndim != 2:
        raise InvalidArgument(f"depth must be a single-channel image, got shape {a.shape}",
                              path=str(path), field="depth")
    return a


def read_depth(path: Path, scale: float, invalid: tuple[int, ...] = (0,)) -> np.ndarray:
    """Depth in metres: stored value / `scale` (stored units per metre); the stored values in
    `invalid`, and NaN/negative values, become 0."""
    raw = read_depth_raw(path)
    depth = raw.astype(np.float32)
    depth /= np.float32(scale)
    bad = np.zeros(raw.shape, bool)
    for value in invalid:
        bad |= raw == value
    if raw.dtype.kind == "f":
        bad |= ~np.isfinite(depth)
    if raw.dtype.kind in "fi":
        bad |= depth < 0
    depth[bad] = 0
    return depth


def check_same_size(color: np.ndarray, depth: np.ndarray, color_path: Path,
                    depth_path: Path) -> None:
    if color.shape[:2] != depth.shape:
        raise InvalidArgument(f"depth is {depth.shape[1]} x {depth.shape[0]} but its colour image "
                              f"{color_path} is {color.shape[1]} x {color.shape[0]}",
                              path=str(depth_path), field="depth")
