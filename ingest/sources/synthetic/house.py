"""Seeded procedural houses with movable obstacles at chokepoints.

`generate_house(seed, rooms=..., floors=..., mode=...)` draws a footprint, cuts it into rooms
(with a full-length hallway when there are many rooms or several floors), joins the rooms by
doorways, stacks floors joined by stairs in the hallway, furnishes every room by type and puts
movable obstacles and fixed look-alikes in doorways as the scenario mode asks. Each draw is
checked on the free-space raster (every room reachable once movable obstacles are moved;
blocking really blocks; non-blocking really does not); a draw that fails is redrawn from the
same seed, so the result is a deterministic function of the arguments.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from herodb.errors import FailedPrecondition, InvalidArgument

from .categories import WALL_COLOURS
from .furniture import furnish_room, stair_keep_out
from .ground_truth import AGENT_RADIUS, all_rooms_connected
from .layout import SLAB, Retry, build_structure, footprint_size, plan_doors, plan_rooms, plan_stairs
from .model import Door, Floor, Furniture, House, Obstacle, Room, Stair, Surface
from .obstacles import MODES, choose_doors, place_obstacles

ATTEMPTS = 200

__all__ = ["generate_house", "House", "Room", "Door", "Stair", "Floor", "Surface", "Furniture",
           "Obstacle", "MODES"]


def _check_args(seed: int, rooms: int | tuple[int, int], floors: int, mode: str,
                obstacles: int | None, lookalikes: int | None) -> tuple[int, int]:
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidArgument(f"seed must be a non-negative integer, got {seed!r}", field="seed")
    lo, hi = (rooms, rooms) if isinstance(rooms, (int, np.integer)) else tuple(rooms)
    if not 3 <= lo <= hi <= 10:
        raise InvalidArgument(f"rooms per floor must be within 3..10, got {rooms!r}", field="rooms")
    if floors not in (1, 2, 3):
        raise InvalidArgument(f"floors must be 1, 2 or 3, got {floors!r}", field="floors")
    if mode not in MODES:
        raise InvalidArgument(f"mode must be one of {', '.join(MODES)}, got {mode!r}", field="mode")
    if obstacles is not None and not (1 if mode != "mixed" else 2) <= obstacles <= 5:
        raise InvalidArgument(f"obstacles must be within {1 if mode != 'mixed' else 2}..5 "
                              f"for mode {mode}, got {obstacles!r}", field="obstacles")
    if lookalikes is not None and not 0 <= lookalikes <= 3:
        raise InvalidArgument(f"lookalikes must be within 0..3, got {lookalikes!r}", field="lookalikes")
    return int(lo), int(hi)


def generate_house(seed: int, *, rooms: int | tuple[int, int] = (3, 10), floors: int = 1,
                   mode: str = "non-blocking", obstacles: int | None = None,
                   lookalikes: int | None = None) -> House:
    """A house drawn from `seed`. `rooms`: rooms per floor (hallway included), a number or an
    inclusive range drawn per floor; `obstacles`: movable obstacles (2..5 drawn if None);
    `lookalikes`: fixed look-alikes (1..2 drawn if None; fewer when the plan has no doorway
    to spare)."""
    lo, hi = _check_args(seed, rooms, floors, mode, obstacles, lookalikes)
    params = {"rooms": [lo, hi], "floors": floors, "mode": mode, "obstacles": obstacles,
              "lookalikes": lookalikes}
    for attempt in range(ATTEMPTS):
        rng = np.random.default_rng([int(seed), attempt])
        try:
            return _draw(rng, int(seed), params, attempt)
        except Retry:
            continue
    raise FailedPrecondition(f"no valid house for seed {seed} with {params} after {ATTEMPTS} draws "
                             f"(too many obstacles for so few rooms?)")


def _draw(rng: np.random.Generator, seed: int, params: dict[str, Any], attempt: int) -> House:
    lo, hi = params["rooms"]
    n_floors, mode = params["floors"], params["mode"]
    counts = [int(rng.integers(lo, hi + 1)) for _ in range(n_floors)]
    k = params["obstacles"] if params["obstacles"] is not None else int(rng.integers(2, 6))
    if mode == "mixed":
        k = max(k, 2)
    n_look = params["lookalikes"] if params["lookalikes"] is not None else int(rng.integers(1, 3))
    t = round(float(rng.uniform(0.1, 0.15)), 2)
    ceiling = round(float(rng.uniform(2.6, 2.8)), 2)
    hallway = n_floors > 1 or min(counts) >= 6 or (min(counts) == 5 and rng.random() < 0.5)
    length, depth, hall_w = footprint_size(rng, counts, hallway, n_floors, ceiling)
    room_list, hall = plan_rooms(rng, counts, hallway, length, depth, hall_w, t)
    floors = [Floor(l, round(l * (ceiling + SLAB), 4), round(l * (ceiling + SLAB) + ceiling, 4))
              for l in range(n_floors)]
    stairs = plan_stairs(room_list, floors, hall, rng, t) if n_floors > 1 else []
    # how loopy the plan is: non-blocking needs detours, blocking needs bridges, mixed both;
    # the later draws of a hard request push further
    p_extra, p_double = {"non-blocking": (min(0.9, 0.6 + 0.05 * attempt), min(1.0, 0.25 + 0.05 * attempt)),
                         "blocking": (0.2, 0.2),
                         "mixed": (0.15 + 0.1 * (attempt % 3), 0.8)}[mode]
    doors = plan_doors(rng, room_list, stairs, t, p_extra=p_extra, p_double=p_double)
    roles, look = choose_doors(rng, room_list, doors, stairs, mode, k, n_look,
                               k_min=None if params["obstacles"] is not None else 2,
                               look_min=None if params["lookalikes"] is not None else 0)
    footprint = (0.0, 0.0, length, depth)
    structure = build_structure(room_list, doors, stairs, floors, footprint, t)
    objects: list[Furniture] = []
    for room in room_list:
        if room.type == "hallway" and stairs:
            continue          # the stair hall stays clear
        room_doors = [d for d in doors if room.id in d.rooms]
        objects += furnish_room(rng, room, floors[room.floor], room_doors,
                                stair_keep_out(stairs, room.floor), AGENT_RADIUS, len(objects) + 1)
    objects += place_obstacles(rng, room_list, doors, floors, roles, look, len(objects) + 1)
    wall_color = WALL_COLOURS[int(rng.integers(len(WALL_COLOURS)))]
    house = House(seed, params, footprint, t, wall_color, floors, room_list, doors, stairs, structure, objects)
    _validate(house)
    return house


def _validate(house: House) -> None:
    if not all_rooms_connected(house, "all"):
        raise Retry("a room is unreachable with the movable obstacles moved")
    connected_as_is = all_rooms_connected(house, "none")
    if house.params["mode"] == "non-blocking" and not connected_as_is:
        raise Retry("non-blocking obstacles cut the free space")
    if house.params["mode"] != "non-blocking" and connected_as_is:
        raise Retry("blocking obstacles leave a way round")
