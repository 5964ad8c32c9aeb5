"""2D instance masks for the object stage's edge affinities.

`SamMaskProvider` runs Segment Anything's automatic mask generator wherever a checkpoint exists;
`GraphMaskProvider` is the weights-free default: Felzenszwalb graph segmentation of the colour
image, split along depth discontinuities so that two objects of one colour at different depths
get different ids.
"""
from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np
from scipy import ndimage
from skimage.measure import label as connected_label
from skimage.segmentation import felzenszwalb

from herodb.errors import FailedPrecondition, InvalidArgument


class MaskProvider(Protocol):
    name: str

    def masks(self, color: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """H x W int32 instance ids of one view, 0 = no mask."""
        ...


def _check(color: np.ndarray, depth: np.ndarray) -> None:
    if color.ndim != 3 or color.shape[2] != 3 or color.dtype != np.uint8:
        raise InvalidArgument(f"colour must be H x W x 3 uint8, got {color.shape} {color.dtype}",
                              field="color")
    if depth.shape != color.shape[:2]:
        raise InvalidArgument(f"depth shape {depth.shape} does not match colour {color.shape[:2]}",
                              field="depth")


class GraphMaskProvider:
    """Felzenszwalb on colour, cut where depth jumps by more than `depth_jump` (relative to the
    depth) between neighbouring pixels; segments under `min_area` pixels (counted at full
    resolution) become 0. Images with a side over `max_side` are segmented at an integer
    downscale and the ids scaled back up (nearest)."""

    name = "graph-felzenszwalb"

    def __init__(self, scale: float = 200.0, sigma: float = 0.8, min_size: int = 100,
                 depth_jump: float = 0.05, min_area: int = 200, max_side: int = 320) -> None:
        self.scale, self.sigma, self.min_size = scale, sigma, min_size
        self.depth_jump, self.min_area, self.max_side = depth_jump, min_area, max_side

    def masks(self, color: np.ndarray, depth: np.ndarray) -> np.ndarray:
        _check(color, depth)
        f = -(-max(color.shape[:2]) // self.max_side)
        if f == 1:
            return self._masks(color, depth, self.min_area)
        small = self._masks(color[::f, ::f], depth[::f, ::f], max(1, self.min_area // f ** 2))
        return np.repeat(np.repeat(small, f, axis=0), f, axis=1)[:color.shape[0], :color.shape[1]]

    def _masks(self, color: np.ndarray, depth: np.ndarray, min_area: int) -> np.ndarray:
        segments = felzenszwalb(color, scale=self.scale, sigma=self.sigma,
                                min_size=self.min_size) + 1
        d = np.nan_to_num(depth.astype(np.float64), nan=0.0)
        valid = d > 0
        jump = np.zeros(d.shape, dtype=bool)
        for axis in (0, 1):
            diff = np.abs(np.diff(d, axis=axis))
            ref = np.minimum(np.delete(d, -1, axis=axis), np.delete(d, 0, axis=axis))
            cut = (diff > self.depth_jump * np.maximum(ref, 1e-6)) & (ref > 0)
            pad = [(0, 0), (0, 0)]
            pad[axis] = (0, 1)
            jump |= np.pad(cut, pad)
        segments[jump | ~valid] = 0
        out = connected_label(segments, background=0, connectivity=1).astype(np.int32)
        sizes = np.bincount(out.ravel())
        out[sizes[out] < min_area] = 0
        # edge pixels take the id of their nearest labelled pixel, so thin cuts do not eat masks
        if (out > 0).any():
            idx = ndimage.distance_transform_edt(out == 0, return_distances=False,
                                                 return_indices=True)
            filled = out[idx[0], idx[1]]
            out = np.where(jump & valid, filled, out)
        return _renumber(out)


def _renumber(ids: np.ndarray) -> np.ndarray:
    """Consecutive ids 1..n, keeping 0 as 0."""
    values, inverse = np.unique(ids, return_inverse=True)
    return (inverse.reshape(ids.shape) + (values[0] != 0)).astype(np.int32)


class SamMaskProvider:
    """Segment Anything (`segment-anything` package) automatic masks from a local checkpoint.
    Masks are painted largest first so smaller (finer) masks win where they overlap."""

    def __init__(self, checkpoint_path: str | Path, model_type: str = "vit_h",
                 device: str = "cpu", **generator_options) -> None:
        path = Path(checkpoint_path)
        if not path.is_file():
            raise FailedPrecondition(f"SAM checkpoint not found: {path}")
        try:
            from segment_anything import SamAutomaticMaskGenerator, sam_model_registry
        except ImportError:
            raise FailedPrecondition("SamMaskProvider needs the 'segment-anything' package, "
                                     "which is not installed; use GraphMaskProvider") from None
        if model_type not in sam_model_registry:
            raise InvalidArgument(f"unknown SAM model type {model_type!r}; known: "
                                  f"{', '.join(sorted(sam_model_registry))}", field="model_type")
        model = sam_model_registry[model_type](checkpoint=str(path)).to(device)
        self._generator = SamAutomaticMaskGenerator(model, **generator_options)
        self.name = f"sam-{model_type}"

    def masks(self, color: np.ndarray, depth: np.ndarray) -> np.ndarray:
        _check(color, depth)
        out = np.zeros(color.shape[:2], dtype=np.int32)
        found = sorted(self._generator.generate(color), key=lambda m: -m["area"])
        for i, m in enumerate(found, start=1):
            out[m["segmentation"]] = i
        return out
