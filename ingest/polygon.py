"""Douglas-Peucker simplification of a polygonal chain, as scikit-image's
`skimage.measure.approximate_polygon` computes it (scikit-image 0.26, BSD-3-Clause).

Why a copy: skimage's module imports `scipy.signal` at its top for another function
(`subdivide_polygon`), and `scipy.signal` imports `scipy.stats`: about a second of CPU in every
process that builds rooms (each Ray worker, each CLI start) for a function that needs only
numpy. The arithmetic below is skimage's, operation for operation, so the outlines are
bit-identical; `tests/ingest/test_polygon.py` checks it against skimage's own function.
"""
from __future__ import annotations

import numpy as np


def approximate_polygon(coords: np.ndarray, tolerance: float) -> np.ndarray:
    """The points of the (K, 2) chain `coords` kept so that every dropped point lies within
    `tolerance` of the simplified chain (its ends always kept); `coords` itself for a tolerance
    <= 0."""
    if tolerance <= 0:
        return coords
    chain = np.zeros(coords.shape[0], bool)
    dists = np.zeros(coords.shape[0])
    chain[0] = chain[-1] = True
    stack = [(0, chain.shape[0] - 1)]
    while stack:
        start, end = stack.pop()
        r0, c0 = coords[start, :]
        r1, c1 = coords[end, :]
        dr, dc = r1 - r0, c1 - c0
        angle = -np.arctan2(dr, dc)
        offset = c0 * np.sin(angle) + r0 * np.cos(angle)
        inner = coords[start + 1:end, :]
        inner_dists = dists[start + 1:end]
        dr0, dc0 = inner[:, 0] - r0, inner[:, 1] - c0
        dr1, dc1 = inner[:, 0] - r1, inner[:, 1] - c1
        # a point that projects inside the segment is measured to the line, else to the nearer end
        perp = np.logical_and(dr0 * dr + dc0 * dc > 0, -dr1 * dr - dc1 * dc > 0)
        eucl = np.logical_not(perp)
        inner_dists[perp] = np.abs(inner[perp, 0] * np.cos(angle)
                                   + inner[perp, 1] * np.sin(angle) - offset)
        inner_dists[eucl] = np.minimum(np.sqrt(dc0[eucl] ** 2 + dr0[eucl] ** 2),
                                       np.sqrt(dc1[eucl] ** 2 + dr1[eucl] ** 2))
        if np.any(inner_dists > tolerance):
            split = start + np.argmax(inner_dists) + 1
            stack.append((split, end))
            stack.append((start, split))
            chain[split] = True
    return coords[chain, :]
