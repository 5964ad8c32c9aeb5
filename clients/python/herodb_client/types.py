"""Typed results of the HeroDB client (plain dataclasses; numpy for geometry)."""
from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

import numpy as np


@dataclass
class EmbeddingSpace:
    model_id: str
    dim: int
    rows: int


@dataclass
class SceneVersion:
    version: int
    created_at: datetime | None
    source: str
    spaces: list[EmbeddingSpace]


@dataclass
class SceneInfo:
    name: str
    scene_id: int
    current_version: int
    versions: list[SceneVersion]
    counted_version: int          # the version `counts` describe
    counts: dict[str, int]        # rows per layer table
    created_at: datetime | None


@dataclass
class DeleteResult:
    scene_deleted: bool
    remaining_versions: list[int]


@dataclass
class Node:
    id: int
    layer: str                    # building, floor, room, object, navnode
    label: str
    floor_id: int | None
    room_id: int | None
    position: np.ndarray | None   # (3,) or None
    attributes: dict[str, Any]    # every column of the node's layer row


@dataclass
class Edge:
    src: int
    dst: int
    kind: str
    length: float | None
    cost: float | None
    via_object: int | None


@dataclass
class SubgraphChunk:
    hop: int
    nodes: list[Node]
    edges: list[Edge]
    truncated: bool


@dataclass
class SearchHit:
    node_id: int
    layer: str
    floor_id: int | None
    room_id: int | None
    label: str
    score: float


@dataclass
class RoomHit:
    room_id: int
    label: str | None
    score: float


@dataclass
class ObjectHit:
    object_id: int
    room_id: int | None
    label: str | None
    centroid: list[float]
    score: float                  # room x object score
    object_score: float


@dataclass
class GroundResult:
    target: str
    room_phrase: str | None
    rooms: list[RoomHit] = field(default_factory=list)
    objects: list[ObjectHit] = field(default_factory=list)


@dataclass
class Interaction:
    object_id: int
    label: str
    cost: float
    node_id: int
    position: np.ndarray          # (3,)


@dataclass
class PathResult:
    reachable: bool
    length: float
    cost: float
    waypoints: np.ndarray         # N x 3
    node_ids: list[int]
    interactions: list[Interaction]
    start_snap: float
    goal_snap: float
    refined: bool = False
    refine_failed: bool = False
    message: str = ""
    # N x 7 (x, y, z, qx, qy, qz, qw): the waypoints, each facing the next one
    poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 7)))
    frame_id: str = "map"


@dataclass
class FloorMap:
    """One floor's occupancy grid in the nav_msgs/OccupancyGrid layout."""
    frame_id: str
    floor_id: int
    level: int
    resolution: float             # metres per cell
    width: int
    height: int
    origin: np.ndarray            # (x, y, z, qx, qy, qz, qw) of cell (0, 0)'s outer corner
    data: np.ndarray              # height x width int8: -1 unknown, 0 free, 100 occupied
    navigable: np.ndarray         # height x width bool


@dataclass
class StageProgress:
    stage: str
    fraction: float
    done: int
    total: int
    message: str


@dataclass
class Job:
    job_id: str
    kind: str                     # ingest_path or ingest_frames
    state: str                    # queued, running, succeeded, failed, cancelled, lost
    scene: str
    version: int
    error: str
    error_code: str
    stages: list[StageProgress]
    frames: int
    created_at: datetime | None
    started_at: datetime | None
    finished_at: datetime | None

    @property
    def done(self) -> bool:
        return self.state in ("succeeded", "failed", "cancelled", "lost")


@dataclass
class JobEvent:
    job: Job
    progress: StageProgress | None


@dataclass
class SceneChange:
    """One committed version of a scene (UpdateScene's answer, WatchScene's messages)."""
    version: int
    changed_node_ids: list[int]
    ops: list[str]
    created_at: datetime | None = None
