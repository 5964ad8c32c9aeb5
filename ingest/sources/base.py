"""What every scene source yields.

Convention (all readers normalise to it): world frame z up, metres; `pose` is the 4x4
camera-to-world transform of an OpenCV camera (x right, y down, z forward); pixel (u, v) with
depth d back-projects to  pose @ [(u - cx) d / fx, (v - cy) d / fy, d, 1].
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterator, Protocol

import numpy as np


@dataclass
class Frame:
    index: int
    color: np.ndarray                   # H x W x 3 uint8
    depth: np.ndarray                   # H x W float32 metres, 0 or NaN where invalid
    intrinsics: np.ndarray              # 3 x 3
    pose: np.ndarray                    # 4 x 4 camera-to-world (convention above)
    timestamp: float | None = None
    name: str = ""                      # file stem or id in the source
    labels: np.ndarray | None = None    # H x W int32 per-pixel semantic ids (ground truth only)
    instances: np.ndarray | None = None  # H x W int32 per-pixel instance ids (ground truth only)


@dataclass
class PointCloud:
    xyz: np.ndarray                     # N x 3 float64 metres, z up
    rgb: np.ndarray                     # N x 3 uint8
    semantic: np.ndarray | None = None  # N int32 source labels (e.g. NYU40 ids), 0 = none
    instance: np.ndarray | None = None  # N int32 instance ids, 0 = none
    label_names: dict[int, str] = field(default_factory=dict)  # semantic id -> name


@dataclass
class SkippedFrame:
    name: str
    reason: str


@dataclass
class NavGraphData:
    """A navigation graph given by the source itself (e.g. Matterport3D connectivity)."""

    ids: list[str]                      # source viewpoint ids, in node order
    xyz: np.ndarray                     # N x 3
    edges: np.ndarray                   # E x 2 node indices
    floor: np.ndarray                   # N floor index (0 = lowest)
    floor_heights: list[float] = field(default_factory=list)


class Source(Protocol):
    """A scene source. Readers implement the parts they have and raise
    `herodb.errors.FailedPrecondition` from the others."""

    format: str
    path: str
    meta: dict[str, Any]
    skipped: list[SkippedFrame]

    def frames(self) -> Iterator[Frame]: ...

    def __len__(self) -> int: ...

    def point_cloud(self) -> PointCloud: ...

    def nav_graph(self) -> NavGraphData: ...
