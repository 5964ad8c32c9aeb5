"""Matching built boxes and regions to the ground truth of a procedural house (top-down)."""
from __future__ import annotations

from typing import Sequence

import numpy as np
from skimage.draw import polygon as fill_polygon

Box2 = tuple[float, float, float, float]      # x0, y0, x1, y1


def box_iou(a: Box2, b: Box2) -> float:
    """Intersection over union of two axis-aligned rectangles (0 when either is empty)."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    inter = max(w, 0.0) * max(h, 0.0)
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def match_boxes(built: Sequence[Box2], truth: Sequence[Box2], min_iou: float = 0.25
                ) -> list[int | None]:
    """For each built box, the index of the ground-truth box it overlaps most (IoU >= min_iou),
    else None. Several built boxes may match one truth box (fragments of one object)."""
    out: list[int | None] = []
    for b in built:
        ious = [box_iou(b, t) for t in truth]
        k = int(np.argmax(ious)) if ious else -1
        out.append(k if k >= 0 and ious[k] >= min_iou else None)
    return out


def region_iou(polygon: np.ndarray, rect: Box2, resolution: float = 0.05) -> float:
    """IoU of a polygon (K x 2, x y) and a rectangle, rasterised at `resolution`."""
    pts = np.asarray(polygon, float)
    lo = np.minimum(pts.min(axis=0), rect[:2]) - resolution
    hi = np.maximum(pts.max(axis=0), rect[2:]) + resolution
    shape = tuple(np.ceil((hi - lo) / resolution).astype(int))[::-1]     # rows (y), cols (x)
    poly = np.zeros(shape, bool)
    rr, cc = fill_polygon((pts[:, 1] - lo[1]) / resolution, (pts[:, 0] - lo[0]) / resolution, shape)
    poly[rr, cc] = True
    box = np.zeros(shape, bool)
    r0, c0 = ((np.array(rect[1::-1]) - lo[::-1]) / resolution).round().astype(int)
    r1, c1 = ((np.array(rect[3:1:-1]) - lo[::-1]) / resolution).round().astype(int)
    box[r0:r1, c0:c1] = True
    union = (poly | box).sum()
    return float((poly & box).sum() / union) if union else 0.0
