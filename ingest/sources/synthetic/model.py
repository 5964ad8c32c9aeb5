"""Plain data of a procedural house. Metres, world z up, boxes axis-aligned.

A `Rect` is (x0, y0, x1, y1). Every floor of a house shares the footprint; floor `level` l
stands at height `Floor.z`. Furniture boxes are axis-aligned; `yaw` only records which way the
piece faces (radians, 0 = +x), e.g. a sofa's seat side.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

from .categories import CATEGORY_ID

Rect = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]


@dataclass
class Floor:
    level: int
    z: float                     # floor surface height
    ceiling: float               # ceiling height (absolute z)


@dataclass
class Room:
    id: int
    floor: int
    type: str                    # one of categories.ROOM_TYPES
    name: str                    # "bedroom 2"
    bounds: Rect                 # interior, between wall faces
    cell: Rect                   # partition cell, between wall centre lines

    @property
    def polygon(self) -> list[list[float]]:
        x0, y0, x1, y1 = self.bounds
        return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]

    @property
    def center(self) -> tuple[float, float]:
        x0, y0, x1, y1 = self.bounds
        return ((x0 + x1) / 2, (y0 + y1) / 2)

    @property
    def area(self) -> float:
        x0, y0, x1, y1 = self.bounds
        return (x1 - x0) * (y1 - y0)


@dataclass
class Door:
    id: int
    floor: int
    rooms: tuple[int, int]
    center: tuple[float, float]  # on the wall centre line
    axis: str                    # direction the wall runs: "x" (door passes along y) or "y"
    width: float
    height: float


@dataclass
class Stair:
    id: int
    floor_from: int
    floor_to: int
    footprint: Rect              # the flight, from first to last step
    direction: tuple[float, float]  # unit vector, bottom -> top
    steps: int
    rise: float
    tread: float
    bottom: Vec3                 # a free standing point before the first step (lower floor)
    top: Vec3                    # a free standing point after the last step (upper floor)
    room_from: int
    room_to: int


@dataclass
class Surface:
    """A structural box: wall piece, floor slab, stair step, railing."""

    kind: str                    # wall | floor | ceiling | stairs | railing
    floor: int
    bbox_min: Vec3
    bbox_max: Vec3

    @property
    def category_id(self) -> int:
        return CATEGORY_ID[self.kind]


@dataclass
class Furniture:
    instance_id: int             # >= 1, unique in the house; 0 is structure / nothing
    label: str
    floor: int
    room_id: int
    bbox_min: Vec3
    bbox_max: Vec3
    color: Vec3                  # RGB in [0, 1]
    yaw: float = 0.0
    movable: bool = False
    shape: str = "box"           # box | sphere (inscribed in the box)

    @property
    def category_id(self) -> int:
        return CATEGORY_ID[self.label]

    @property
    def centroid(self) -> Vec3:
        return tuple((a + b) / 2 for a, b in zip(self.bbox_min, self.bbox_max))  # type: ignore


@dataclass
class Obstacle(Furniture):
    """An object standing in a doorway. `movable` obstacles are the paper's four kinds; fixed
    look-alikes (`role == "lookalike"`) have an obstacle's size and colour but cannot be moved."""

    door_id: int = -1
    role: str = ""               # shortcut | only-way | lookalike


@dataclass
class House:
    seed: int
    params: dict[str, Any]
    footprint: Rect
    wall_thickness: float
    wall_color: Vec3
    floors: list[Floor] = field(default_factory=list)
    rooms: list[Room] = field(default_factory=list)
    doors: list[Door] = field(default_factory=list)
    stairs: list[Stair] = field(default_factory=list)
    structure: list[Surface] = field(default_factory=list)
    objects: list[Furniture] = field(default_factory=list)   # furniture and obstacles

    @property
    def obstacles(self) -> list[Obstacle]:
        return [o for o in self.objects if isinstance(o, Obstacle)]

    @property
    def movable_obstacles(self) -> list[Obstacle]:
        return [o for o in self.obstacles if o.movable]

    def rooms_on(self, level: int) -> list[Room]:
        return [r for r in self.rooms if r.floor == level]

    def room(self, room_id: int) -> Room:
        return self.rooms[room_id]

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["objects"] = [dict(asdict(o), kind="obstacle" if isinstance(o, Obstacle) else "furniture")
                        for o in self.objects]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "House":
        def build(kind: type, item: dict[str, Any]):
            names = {f.name for f in fields(kind)}
            return kind(**{k: _tuples(v) for k, v in item.items() if k in names})

        objects = [build(Obstacle if o.get("kind") == "obstacle" else Furniture, o)
                   for o in d["objects"]]
        return cls(seed=d["seed"], params=d["params"], footprint=tuple(d["footprint"]),
                   wall_thickness=d["wall_thickness"], wall_color=tuple(d["wall_color"]),
                   floors=[build(Floor, f) for f in d["floors"]],
                   rooms=[build(Room, r) for r in d["rooms"]],
                   doors=[build(Door, x) for x in d["doors"]],
                   stairs=[build(Stair, s) for s in d["stairs"]],
                   structure=[build(Surface, s) for s in d["structure"]], objects=objects)


def _tuples(v: Any) -> Any:
    return tuple(_tuples(x) for x in v) if isinstance(v, list) else v
