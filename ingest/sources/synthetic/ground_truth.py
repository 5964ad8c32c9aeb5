"""Ground truth of a procedural house: free space per floor (with any set of obstacles moved
away), connectivity across floors through the stairs, JSON export, save and load.

Free-space raster convention (as planner/voronoi.py): cell (r, c) has its centre at
x = origin_x + (c + 0.5) * res, y = origin_y + (r + 0.5) * res. `FreeSpace.mask` is True where
the centre of a disc-shaped agent of `radius` can stand: on this floor's walkable surface (rooms
and doorways, not stair openings), farther than `radius` from walls, railings, stair flights and
every object standing on the floor that has not been moved.
"""
from __future__ import annotations

import base64
import json
import os
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np
from scipy import ndimage

from herodb.errors import InvalidArgument, NotFound

from .categories import LABEL_NAMES
from .model import House, Obstacle
from .raster import Grid, clearance_mask

AGENT_RADIUS = 0.2       # metres; obstacles in doorways leave gaps narrower than 2x this
RESOLUTION = 0.05
NAV_HEIGHT = 1.8         # things whose bottom is below floor + this block the agent
MARGIN = 0.25            # raster margin round the footprint (outer walls stand half outside)


@dataclass
class FreeSpace:
    floor: int
    z: float
    origin: tuple[float, float]
    resolution: float
    radius: float
    mask: np.ndarray             # H x W bool

    def cell(self, x: float, y: float) -> tuple[int, int]:
        return (int(np.floor((y - self.origin[1]) / self.resolution)),
                int(np.floor((x - self.origin[0]) / self.resolution)))

    def is_free(self, x: float, y: float) -> bool:
        r, c = self.cell(x, y)
        return 0 <= r < self.mask.shape[0] and 0 <= c < self.mask.shape[1] and bool(self.mask[r, c])


def _moved_ids(house: House, moved: Iterable[int] | str) -> set[int]:
    if moved == "all":
        return {o.instance_id for o in house.movable_obstacles}
    if moved in ("none", None):
        return set()
    ids = set(moved)  # type: ignore[arg-type]
    movable = {o.instance_id for o in house.movable_obstacles}
    known = {o.instance_id for o in house.objects}
    for i in sorted(ids):
        if i not in known:
            raise NotFound(f"house has no object with instance id {i}")
        if i not in movable:
            raise InvalidArgument(f"object {i} ({house.objects[i - 1].label}) is not movable",
                                  field="moved")
    return ids


def grid(house: House, res: float = RESOLUTION) -> Grid:
    return Grid.covering(house.footprint, res, margin=MARGIN)


def walkable(house: House, level: int, res: float = RESOLUTION) -> np.ndarray:
    """Cells of this floor's surface (rooms and doorways minus stair openings), no obstacles."""
    g = grid(house, res)
    mask = np.zeros(g.shape, bool)
    for r in house.rooms_on(level):
        g.fill(mask, r.bounds)
    h = house.wall_thickness / 2
    for d in house.doors:
        if d.floor == level:
            (cx, cy), w = d.center, d.width / 2
            g.fill(mask, (cx - w, cy - h, cx + w, cy + h) if d.axis == "x"
                   else (cx - h, cy - w, cx + h, cy + w))
    return mask


def occupied(house: House, level: int, moved: Iterable[int] | str = (),
             res: float = RESOLUTION) -> np.ndarray:
    """Cells covered (top-down) by anything that blocks an agent on this floor."""
    g = grid(house, res)
    z = house.floors[level].z
    gone = _moved_ids(house, moved)
    mask = np.zeros(g.shape, bool)
    for s in house.structure:
        if s.floor == level and s.kind in ("wall", "railing", "stairs") and s.bbox_min[2] < z + NAV_HEIGHT:
            g.fill(mask, (s.bbox_min[0], s.bbox_min[1], s.bbox_max[0], s.bbox_max[1]))
    for s in house.stairs:            # the opening of the flight coming up from below
        if s.floor_to == level:
            g.fill(mask, s.footprint)
    for o in house.objects:
        if o.floor == level and o.instance_id not in gone and o.bbox_min[2] < z + NAV_HEIGHT:
            g.fill_object(mask, o)
    return mask


def free_space(house: House, level: int, moved: Iterable[int] | str = (), *,
               radius: float = AGENT_RADIUS, res: float = RESOLUTION) -> FreeSpace:
    """Where the agent can stand on floor `level` once the obstacles in `moved` (instance ids,
    or "all" for every movable obstacle) have been moved away."""
    if not 0 <= level < len(house.floors):
        raise InvalidArgument(f"house has floors 0..{len(house.floors) - 1}", field="level")
    g = grid(house, res)
    mask = clearance_mask(walkable(house, level, res) & ~occupied(house, level, moved, res), res, radius)
    return FreeSpace(level, house.floors[level].z, g.origin, res, radius, mask)


@dataclass
class Connectivity:
    """Connected components of the free space of all floors, joined through the stairs.
    `labels[level]` holds house-wide component ids (0 = not free)."""

    spaces: list[FreeSpace]
    labels: list[np.ndarray]

    def room_component(self, house: House, room_id: int) -> int:
        """The component covering most of the room's free cells (0 if the room has none)."""
        room = house.room(room_id)
        space, labels = self.spaces[room.floor], self.labels[room.floor]
        g = Grid(space.origin, space.resolution, space.mask.shape)
        vals = labels[g.span(room.bounds)]
        vals = vals[vals > 0]
        return int(np.bincount(vals).argmax()) if vals.size else 0

    def reachable(self, house: House, a: int, b: int) -> bool:
        ca = self.room_component(house, a)
        return ca > 0 and ca == self.room_component(house, b)


def connectivity(house: House, moved: Iterable[int] | str = (), *, radius: float = AGENT_RADIUS,
                 res: float = RESOLUTION) -> Connectivity:
    spaces = [free_space(house, f.level, moved, radius=radius, res=res) for f in house.floors]
    labels, offset = [], 0
    for s in spaces:
        lab, n = ndimage.label(s.mask)
        labels.append(np.where(lab > 0, lab + offset, 0))
        offset += n
    parent = list(range(offset + 1))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for st in house.stairs:
        lo, hi = spaces[st.floor_from], spaces[st.floor_to]
        a = labels[st.floor_from][lo.cell(*st.bottom[:2])]
        b = labels[st.floor_to][hi.cell(*st.top[:2])]
        if a and b:
            parent[find(a)] = find(b)
    roots = np.array([find(i) for i in range(offset + 1)])
    return Connectivity(spaces, [roots[lab] for lab in labels])


def all_rooms_connected(house: House, moved: Iterable[int] | str = (), **kw: Any) -> bool:
    conn = connectivity(house, moved, **kw)
    comps = {conn.room_component(house, r.id) for r in house.rooms}
    return 0 not in comps and len(comps) == 1


# ---- export ---------------------------------------------------------------------------------

def encode_mask(mask: np.ndarray) -> dict[str, Any]:
    return {"shape": list(mask.shape), "packbits_b64": base64.b64encode(np.packbits(mask)).decode()}


def decode_mask(d: dict[str, Any]) -> np.ndarray:
    shape = tuple(d["shape"])
    bits = np.unpackbits(np.frombuffer(base64.b64decode(d["packbits_b64"]), np.uint8))
    return bits[: shape[0] * shape[1]].reshape(shape).astype(bool)


def export_ground_truth(house: House, *, res: float = RESOLUTION,
                        radius: float = AGENT_RADIUS) -> dict[str, Any]:
    """Everything an evaluation needs, JSON-able. Free-space rasters come twice per floor: with
    every obstacle in place (`moved: "none"`) and with every movable one moved (`"all"`)."""
    objects = []
    for o in house.objects:
        d = asdict(o)
        kind = "furniture" if not isinstance(o, Obstacle) else "lookalike" if o.role == "lookalike" else "obstacle"
        d.update(category_id=o.category_id, centroid=list(o.centroid), kind=kind)
        objects.append(d)
    rasters = []
    for f in house.floors:
        for moved in ("none", "all"):
            s = free_space(house, f.level, moved, radius=radius, res=res)
            rasters.append({"floor": f.level, "z": s.z, "origin": list(s.origin), "resolution": res,
                            "radius": radius, "moved": moved, "mask": encode_mask(s.mask)})
    return {
        "seed": house.seed, "params": house.params, "footprint": list(house.footprint),
        "wall_thickness": house.wall_thickness,
        "floors": [asdict(f) for f in house.floors],
        "rooms": [dict(asdict(r), polygon=r.polygon, center=list(r.center), area=r.area)
                  for r in house.rooms],
        "doors": [asdict(d) for d in house.doors],
        "stairs": [asdict(s) for s in house.stairs],
        "structure": [dict(asdict(s), category_id=s.category_id) for s in house.structure],
        "objects": objects,
        "obstacles": [{"instance_id": o.instance_id, "label": o.label, "movable": o.movable,
                       "role": o.role, "door_id": o.door_id, "floor": o.floor,
                       "center": list(o.centroid)} for o in house.obstacles],
        "free_space": rasters,
        "label_names": {str(k): v for k, v in LABEL_NAMES.items()},
    }


def save(house: House, directory: str | Path) -> Path:
    """Write `house.json` (the full house, reloadable) and `ground_truth.json` into `directory`;
    each file appears whole or not at all."""
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    for name, payload in (("house.json", house.to_dict()), ("ground_truth.json", export_ground_truth(house))):
        fd, tmp = tempfile.mkstemp(dir=out, prefix=f".{name}.")
        with os.fdopen(fd, "w") as fh:
            json.dump(payload, fh)
        os.replace(tmp, out / name)
    return out


def load(directory: str | Path) -> House:
    path = Path(directory) / "house.json"
    if not path.is_file():
        raise InvalidArgument("no house.json here (not a directory written by synthetic.save)",
                              path=str(path))
    try:
        return House.from_dict(json.loads(path.read_text()))
    except (ValueError, KeyError, TypeError) as e:
        raise InvalidArgument(f"not a valid house: {e}", path=str(path)) from e


def describe(house: House) -> dict[str, Any]:
    """A short JSON-able summary: counts, rooms with their contents, obstacles."""
    rooms = []
    for r in house.rooms:
        inside = [o for o in house.objects if o.room_id == r.id and not isinstance(o, Obstacle)]
        rooms.append({"room": r.id, "floor": r.floor, "name": r.name, "type": r.type,
                      "area_m2": round(r.area, 2),
                      "doors": sum(r.id in d.rooms for d in house.doors),
                      "objects": ", ".join(o.label for o in inside)})
    return {
        "seed": house.seed, "params": house.params, "footprint_m": list(house.footprint[2:]),
        "floors": len(house.floors), "rooms": len(house.rooms), "doors": len(house.doors),
        "stairs": len(house.stairs), "furniture": len(house.objects) - len(house.obstacles),
        "obstacles": [{"instance_id": o.instance_id, "label": o.label, "movable": o.movable,
                       "role": o.role, "door": o.door_id,
                       "between": [house.room(i).name for i in house.doors[o.door_id].rooms]}
                      for o in house.obstacles],
        "all_rooms_reachable_when_moved": all_rooms_connected(house, "all"),
        "all_rooms_reachable_as_is": all_rooms_connected(house, "none"),
        "room_list": rooms,
    }
