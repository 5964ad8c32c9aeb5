"""Fusion: posed RGB-D frames -> one voxelised coloured point cloud, keeping which views see
which points (the room and object stages need per-view visibility).

Frames are back-projected (convention of `ingest.sources.base`), accumulated into a sparse voxel
grid by averaging (position, colour, and per-voxel label votes), then every kept view is
projected against the fused points with a depth test to record which points it sees.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from ingest.sources.base import Frame, PointCloud


@dataclass
class View:
    """One frame kept for semantics (a subsample of the capture bounds memory)."""

    index: int
    pose: np.ndarray            # 4 x 4 camera-to-world
    intrinsics: np.ndarray      # 3 x 3
    width: int
    height: int
    color: np.ndarray           # H x W x 3 uint8 (for masks and crops)
    depth: np.ndarray           # H x W float32 metres, 0 where invalid
    point_idx: np.ndarray       # (M,) int64 indices into FusedCloud points visible in this view
    pixel: np.ndarray           # (M,) int64 flat pixel index v * width + u of each visible point
    labels: np.ndarray | None = None     # H x W int32 source semantic ids (oracle setting only)


@dataclass
class FusedCloud:
    xyz: np.ndarray                      # N x 3 float64
    rgb: np.ndarray                      # N x 3 uint8
    normals: np.ndarray | None = None    # N x 3 unit, or None
    semantic: np.ndarray | None = None   # N int32 source labels (oracle setting; never forms objects)
    instance: np.ndarray | None = None   # N int32 ground-truth instance ids (evaluation only)
    label_names: dict[int, str] = field(default_factory=dict)
    views: list[View] = field(default_factory=list)   # empty for point-cloud sources
    camera_positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # F x 3

    def __len__(self) -> int:
        return int(self.xyz.shape[0])
