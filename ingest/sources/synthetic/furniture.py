"""Furniture per room type: plausible sizes and colours, backs against walls, never in front of a
doorway, and never cutting a room's free space apart (checked on a raster after every piece)."""
from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from .categories import COLOURS
from .layout import Retry
from .model import Door, Floor, Furniture, Rect, Room, Stair
from .raster import Grid, clearance_mask

# label -> (width along the wall, depth into the room, height) ranges in metres
CATALOG: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    "bed": ((1.4, 1.8), (1.95, 2.1), (0.45, 0.6)),
    "nightstand": ((0.4, 0.5), (0.35, 0.45), (0.5, 0.6)),
    "wardrobe": ((1.0, 1.8), (0.55, 0.65), (1.9, 2.2)),
    "desk": ((1.0, 1.4), (0.55, 0.7), (0.72, 0.76)),
    "chair": ((0.42, 0.5), (0.42, 0.5), (0.8, 0.95)),
    "shelf": ((0.6, 1.2), (0.28, 0.4), (1.4, 2.0)),
    "toilet": ((0.38, 0.45), (0.65, 0.75), (0.7, 0.8)),
    "sink": ((0.5, 0.7), (0.4, 0.5), (0.82, 0.9)),
    "bathtub": ((1.5, 1.7), (0.7, 0.8), (0.5, 0.6)),
    "refrigerator": ((0.6, 0.8), (0.65, 0.75), (1.7, 1.9)),
    "counter": ((1.2, 2.4), (0.6, 0.65), (0.88, 0.92)),
    "stove": ((0.6, 0.6), (0.6, 0.62), (0.88, 0.92)),
    "sofa": ((1.8, 2.4), (0.85, 1.0), (0.75, 0.9)),
    "armchair": ((0.8, 0.95), (0.8, 0.95), (0.8, 0.95)),
    "tv stand": ((1.2, 1.8), (0.4, 0.5), (0.45, 0.55)),
    "tv": ((1.0, 1.2), (0.06, 0.1), (0.6, 0.8)),
    "coffee table": ((0.9, 1.2), (0.5, 0.7), (0.4, 0.45)),
    "dining table": ((1.4, 1.8), (0.8, 1.0), (0.74, 0.76)),
    "cabinet": ((0.8, 1.4), (0.4, 0.5), (0.8, 1.0)),
    "plant": ((0.35, 0.5), (0.35, 0.5), (0.6, 1.2)),
}

# room type -> (label, probability) in placement order
RECIPES: dict[str, list[tuple[str, float]]] = {
    "bedroom": [("bed", 1), ("wardrobe", 0.9), ("nightstand", 0.8), ("desk", 0.35), ("shelf", 0.3),
                ("plant", 0.2)],
    "bathroom": [("toilet", 1), ("sink", 1), ("bathtub", 0.6), ("cabinet", 0.3)],
    "kitchen": [("refrigerator", 1), ("counter", 1), ("stove", 0.8), ("counter", 0.5), ("cabinet", 0.3)],
    "living room": [("sofa", 1), ("tv stand", 1), ("armchair", 0.6), ("shelf", 0.5), ("plant", 0.5)],
    "dining room": [("dining table", 1), ("cabinet", 0.7), ("plant", 0.4), ("shelf", 0.3)],
    "study": [("desk", 1), ("shelf", 1), ("shelf", 0.5), ("cabinet", 0.5), ("armchair", 0.3)],
    "hallway": [("cabinet", 0.5), ("plant", 0.4), ("shelf", 0.3)],
}
WALL_GAP = 0.02          # between a piece and the wall behind it
DOOR_ZONE = 1.0          # depth kept clear in front of every doorway
RES = 0.05


def jitter_colour(rng: np.random.Generator, label: str) -> tuple[float, float, float]:
    base = COLOURS[label][int(rng.integers(len(COLOURS[label])))]
    return tuple(round(float(np.clip(c + rng.uniform(-0.04, 0.04), 0, 1)), 4) for c in base)  # type: ignore


def door_zone(door: Door, room: Room, depth: float) -> Rect:
    """The rectangle in front of `door` inside `room`, `depth` deep, 0.15 m wider each side."""
    x0, y0, x1, y1 = room.bounds
    cx, cy = door.center
    half = door.width / 2 + 0.15
    if door.axis == "x":
        return (cx - half, y0, cx + half, y0 + depth) if abs(cy - y0) < abs(cy - y1) else \
            (cx - half, y1 - depth, cx + half, y1)
    return (x0, cy - half, x0 + depth, cy + half) if abs(cx - x0) < abs(cx - x1) else \
        (x1 - depth, cy - half, x1, cy + half)


def approach_point(door: Door, room: Room, inset: float = 0.45) -> tuple[float, float]:
    z = door_zone(door, room, inset)
    cx, cy = door.center
    if door.axis == "x":
        return (cx, z[3] if abs(z[1] - room.bounds[1]) < 1e-6 else z[1])
    return (z[2] if abs(z[0] - room.bounds[0]) < 1e-6 else z[0], cy)


def _overlap(a: Rect, b: Rect, gap: float = 0.0) -> bool:
    return a[0] < b[2] + gap and b[0] < a[2] + gap and a[1] < b[3] + gap and b[1] < a[3] + gap


class _RoomFurnisher:
    def __init__(self, rng: np.random.Generator, room: Room, floor: Floor, doors: list[Door],
                 keep_out: list[Rect], radius: float, next_id: int) -> None:
        self.rng, self.room, self.z, self.radius = rng, room, floor.z, radius
        self.keep_out = [door_zone(d, room, DOOR_ZONE) for d in doors] + keep_out
        self.grid = Grid.covering(room.bounds, RES, margin=RES)
        self.blocked = np.ones(self.grid.shape, bool)
        self.grid.fill(self.blocked, room.bounds, False)
        self.anchors = [self.grid.cell(*approach_point(d, room)) for d in doors]
        self.placed: list[Furniture] = []
        self.next_id = next_id

    def _connected(self, blocked: np.ndarray) -> bool:
        free = clearance_mask(~blocked, RES, self.radius)
        labels, _ = ndimage.label(free)
        ids = {labels[a] for a in self.anchors}
        if not ids or 0 in ids or len(ids) > 1:
            return False
        return (labels == ids.pop()).sum() >= 0.85 * free.sum()

    def try_place(self, label: str, rect: Rect, height: float, yaw: float, z: float | None = None,
                  check: bool = True) -> Furniture | None:
        if check:
            x0, y0, x1, y1 = self.room.bounds
            if rect[0] < x0 - 1e-6 or rect[1] < y0 - 1e-6 or rect[2] > x1 + 1e-6 or rect[3] > y1 + 1e-6:
                return None
            if any(_overlap(rect, k) for k in self.keep_out):
                return None
            if any(_overlap(rect, (p.bbox_min[0], p.bbox_min[1], p.bbox_max[0], p.bbox_max[1]), 0.03)
                   for p in self.placed if p.label != "tv"):
                return None
            blocked = self.blocked.copy()
            self.grid.fill(blocked, rect)
            if not self._connected(blocked):
                return None
            self.blocked = blocked
        z0 = self.z if z is None else z
        piece = Furniture(self.next_id, label, self.room.floor, self.room.id,
                          (round(rect[0], 4), round(rect[1], 4), round(z0, 4)),
                          (round(rect[2], 4), round(rect[3], 4), round(z0 + height, 4)),
                          jitter_colour(self.rng, label), round(yaw, 4))
        self.next_id += 1
        self.placed.append(piece)
        return piece

    def size(self, label: str) -> tuple[float, float, float]:
        return tuple(round(float(self.rng.uniform(*r)), 3) for r in CATALOG[label])  # type: ignore

    def against_wall(self, label: str, sides: list[int] | None = None,
                     size: tuple[float, float, float] | None = None) -> Furniture | None:
        w, d, h = size or self.size(label)
        x0, y0, x1, y1 = self.room.bounds
        g = WALL_GAP
        for _ in range(25):
            side = int(self.rng.choice(sides)) if sides else int(self.rng.integers(4))
            along = (x0, x1) if side < 2 else (y0, y1)
            if along[1] - along[0] < w + 0.1:
                continue
            p = float(self.rng.uniform(along[0] + 0.05, along[1] - 0.05 - w))
            rect, yaw = [((p, y0 + g, p + w, y0 + g + d), math.pi / 2),
                         ((p, y1 - g - d, p + w, y1 - g), -math.pi / 2),
                         ((x0 + g, p, x0 + g + d, p + w), 0.0),
                         ((x1 - g - d, p, x1 - g, p + w), math.pi)][side]
            piece = self.try_place(label, rect, h, yaw)
            if piece is not None:
                return piece
        return None

    def in_front(self, label: str, of: Furniture, gap: float) -> Furniture | None:
        w, d, h = self.size(label)
        cx, cy, _ = of.centroid
        ux, uy = round(math.cos(of.yaw)), round(math.sin(of.yaw))
        size_x, size_y = of.bbox_max[0] - of.bbox_min[0], of.bbox_max[1] - of.bbox_min[1]
        off = (abs(ux) * size_x + abs(uy) * size_y) / 2 + gap + d / 2
        px, py = cx + ux * off, cy + uy * off
        hx, hy = (d / 2, w / 2) if ux else (w / 2, d / 2)
        return self.try_place(label, (px - hx, py - hy, px + hx, py + hy), h, of.yaw + math.pi)

    def on_top(self, label: str, of: Furniture) -> Furniture:
        w, d, h = self.size(label)
        w = min(w, max(of.bbox_max[0] - of.bbox_min[0], of.bbox_max[1] - of.bbox_min[1]) - 0.1)
        cx, cy, _ = of.centroid
        ux, uy = round(math.cos(of.yaw)), round(math.sin(of.yaw))
        # stand at the back of the piece (against the wall), facing the same way
        back = (abs(ux) * (of.bbox_max[0] - of.bbox_min[0]) + abs(uy) * (of.bbox_max[1] - of.bbox_min[1])) / 2
        px, py = cx - ux * (back - d / 2 - 0.05), cy - uy * (back - d / 2 - 0.05)
        hx, hy = (d / 2, w / 2) if ux else (w / 2, d / 2)
        return self.try_place(label, (px - hx, py - hy, px + hx, py + hy), h, of.yaw,  # type: ignore
                              z=of.bbox_max[2], check=False)

    def centred(self, label: str) -> Furniture | None:
        w, d, h = self.size(label)
        x0, y0, x1, y1 = self.room.bounds
        cx, cy = self.room.center
        along_x = (x1 - x0) >= (y1 - y0)
        hx, hy = (w / 2, d / 2) if along_x else (d / 2, w / 2)
        for _ in range(10):
            px, py = cx + self.rng.uniform(-0.3, 0.3), cy + self.rng.uniform(-0.3, 0.3)
            piece = self.try_place(label, (px - hx, py - hy, px + hx, py + hy), h,
                                   0.0 if along_x else math.pi / 2)
            if piece is not None:
                return piece
        return None

    def chairs_around(self, table: Furniture) -> None:
        (x0, y0, _), (x1, y1, _) = table.bbox_min, table.bbox_max
        long_x = (x1 - x0) >= (y1 - y0)
        n = 2 if max(x1 - x0, y1 - y0) < 1.6 else 3
        for k in range(n):
            t = (k + 0.5) / n
            for sgn in (-1, 1):
                w, d, h = self.size("chair")
                if long_x:
                    px, py = x0 + t * (x1 - x0), (y0 - 0.05 - d / 2) if sgn < 0 else (y1 + 0.05 + d / 2)
                    yaw = math.pi / 2 if sgn < 0 else -math.pi / 2
                else:
                    px, py = (x0 - 0.05 - d / 2) if sgn < 0 else (x1 + 0.05 + d / 2), y0 + t * (y1 - y0)
                    yaw = 0.0 if sgn < 0 else math.pi
                self.try_place("chair", (px - w / 2, py - d / 2, px + w / 2, py + d / 2), h, yaw)
        for sgn in (-1, 1):                     # one at each end
            w, d, h = self.size("chair")
            if long_x:
                px, py = (x0 - 0.05 - d / 2) if sgn < 0 else (x1 + 0.05 + d / 2), (y0 + y1) / 2
                yaw = 0.0 if sgn < 0 else math.pi
            else:
                px, py = (x0 + x1) / 2, (y0 - 0.05 - d / 2) if sgn < 0 else (y1 + 0.05 + d / 2)
                yaw = math.pi / 2 if sgn < 0 else -math.pi / 2
            self.try_place("chair", (px - d / 2, py - w / 2, px + d / 2, py + w / 2) if long_x
                           else (px - w / 2, py - d / 2, px + w / 2, py + d / 2), h, yaw)


def furnish_room(rng: np.random.Generator, room: Room, floor: Floor, doors: list[Door],
                 keep_out: list[Rect], radius: float, next_id: int) -> list[Furniture]:
    f = _RoomFurnisher(rng, room, floor, doors, keep_out, radius, next_id)
    sofa = None
    for label, p in RECIPES[room.type]:
        if rng.random() >= p:
            continue
        if label == "dining table":
            x0, y0, x1, y1 = room.bounds
            # centred where chairs fit all round, else against a wall
            table = f.centred(label) if min(x1 - x0, y1 - y0) >= 2.9 else None
            table = table or f.against_wall(label)
            if table is not None:
                f.chairs_around(table)
        elif label == "tv stand":
            opposite = None
            if sofa is not None:
                ux, uy = round(math.cos(sofa.yaw)), round(math.sin(sofa.yaw))
                opposite = [{(0, 1): 1, (0, -1): 0, (1, 0): 3, (-1, 0): 2}[(ux, uy)]]
            stand = f.against_wall(label, opposite) or (f.against_wall(label) if opposite else None)
            if stand is not None:
                f.on_top("tv", stand)
        else:
            piece = f.against_wall(label)
            if piece is None and label == "bed":        # a single bed where a double does not fit
                piece = f.against_wall(label, size=(round(float(rng.uniform(0.9, 1.0)), 3), 1.95, 0.5))
            if piece is None and p == 1 and label == RECIPES[room.type][0][0]:
                raise Retry(f"no place for the {label} of {room.name}")
            if piece is not None and label == "desk":
                f.in_front("chair", piece, 0.05)
            if piece is not None and label == "sofa":
                sofa = piece
                if rng.random() < 0.7:
                    f.in_front("coffee table", piece, 0.4)
    return f.placed


def stair_keep_out(stairs: list[Stair], level: int) -> list[Rect]:
    """Stair flights (and openings) on a floor, with their approaches, kept free of furniture."""
    out = []
    for s in stairs:
        if level in (s.floor_from, s.floor_to):
            x0, y0, x1, y1 = s.footprint
            out.append((x0 - 1.0, y0, x1 + 1.0, y1))
    return out
