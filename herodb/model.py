"""Plain data of one scene version, as `Database.write_scene` takes it and `Scene` returns it.

Node ids are integers unique across all layers of one scene version (a building, a floor, a
room, an object and a nav node never share an id), so an edge names its ends by id alone.
Coordinates are metres in the source's frame, z up.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

LAYERS = ("building", "floor", "room", "object", "navnode")
SEARCH_LAYERS = (*LAYERS, "frame")     # what may carry vectors: the node layers and frames
EDGE_KINDS = ("contains", "nav", "stairs", "interacts", "adjacent")
NAVNODE_KINDS = ("free", "interactive")


@dataclass
class Building:
    id: int
    name: str = ""


@dataclass
class Floor:
    id: int
    building_id: int
    level: int
    z_floor: float
    z_ceiling: float
    name: str = ""


@dataclass
class Room:
    id: int
    floor_id: int
    polygon: list[list[float]]          # [[x, y], ...] outline, not closed
    label: str | None = None
    caption: str | None = None
    centroid: list[float] | None = None  # [x, y, z]; polygon centroid at floor height if None
    area: float | None = None            # m^2; from the polygon if None
    z_min: float | None = None
    z_max: float | None = None


@dataclass
class Object:
    id: int
    room_id: int | None
    floor_id: int
    centroid: list[float]
    bbox_min: list[float]
    bbox_max: list[float]
    label: str | None = None
    caption: str | None = None
    n_points: int = 0
    color: list[float] | None = None     # mean RGB in [0, 1]
    movable: bool = False
    movability_score: float | None = None
    movability_source: str | None = None  # text|clip|vlm|interaction|ground_truth|client
    interaction_cost: float | None = None  # length-equivalent metres to pass it


@dataclass
class NavNode:
    id: int
    floor_id: int
    x: float
    y: float
    z: float
    kind: str = "free"                   # free | interactive
    room_id: int | None = None
    object_id: int | None = None         # the obstacle an interactive node stands for
    clearance: float | None = None       # metres to the nearest occupied cell
    name: str | None = None              # the source's own id (e.g. a Matterport viewpoint)


@dataclass
class Edge:
    src: int
    dst: int
    # nav | stairs between nav nodes; interacts: a nav edge to or from an interactive node,
    # whose passage moves `via_object` (derived from that node's object_id when None);
    # adjacent: room-room or object-object. `contains` edges are derived from parent ids.
    kind: str
    length: float | None = None
    cost: float | None = None
    via_object: int | None = None


@dataclass
class FrameRecord:
    id: int
    pose: np.ndarray                     # 4x4 camera-to-world
    intrinsics: np.ndarray               # 3x3
    width: int
    height: int
    timestamp: float | None = None
    room_id: int | None = None
    visibility_weight: float | None = None


@dataclass
class FloorMap:
    floor_id: int
    resolution: float                    # metres per cell
    origin: tuple[float, float]          # world (x, y) of cell (row 0, col 0)'s corner
    occupancy: np.ndarray                # H x W uint8: 0 free, 1 occupied, 255 unknown
    navigable: np.ndarray                # H x W bool
    # H x W bool: cells the structure blocks (walls dilated by the robot radius, as the ingest
    # computes them); None if unknown (maps written before schema 4)
    static: np.ndarray | None = None


POINT_LAYERS = ("object", "room", "floor")


@dataclass
class PointSet:
    """Downsampled coloured points of one node: an object, a room's structure (walls, floor,
    ceiling: its object points excluded) or a floor's points outside every room."""

    node_id: int
    xyz: np.ndarray                      # N x 3 float32
    rgb: np.ndarray                      # N x 3 uint8


@dataclass
class EmbeddingSet:
    """Vectors of one embedding space for some nodes of the scene."""

    model_id: str
    node_ids: np.ndarray                 # (N,) int64
    vectors: np.ndarray                  # (N, D) float32, unit rows
    @property
    def dim(self) -> int:
        return int(self.vectors.shape[1])


@dataclass
class SceneGraph:
    buildings: list[Building] = field(default_factory=list)
    floors: list[Floor] = field(default_factory=list)
    rooms: list[Room] = field(default_factory=list)
    objects: list[Object] = field(default_factory=list)
    navnodes: list[NavNode] = field(default_factory=list)
    edges: list[Edge] = field(default_factory=list)
    frames: list[FrameRecord] = field(default_factory=list)
    floor_maps: list[FloorMap] = field(default_factory=list)
    points: list[PointSet] = field(default_factory=list)
    embeddings: list[EmbeddingSet] = field(default_factory=list)
    source: str = "client"
    params: dict[str, Any] = field(default_factory=dict)
    stats: dict[str, Any] = field(default_factory=dict)
