"""Movable obstacles (the paper's carton, screen, trolley, ball) and fixed look-alikes, standing in
doorways chosen on the room graph (rooms = nodes, doorways and stairs = edges):

- non-blocking: every obstructed doorway has a detour (the graph stays connected without them);
- blocking: each obstructed doorway is the only way into a region (a bridge of the graph);
- mixed: at least one of each.

Fixed look-alikes only ever stand in doorways the plan can do without, so every room stays
reachable once the movable obstacles are moved; among those they take the chokepoints (the
doorways with the longest detour), so that judging one movable is tempting and costs a failed
push.
"""
from __future__ import annotations

import networkx as nx
import numpy as np

from .categories import LOOKALIKES, OBSTACLES
from .furniture import jitter_colour
from .layout import Retry
from .model import Door, Floor, Obstacle, Room, Stair

MODES = ("non-blocking", "blocking", "mixed")


def _graph(rooms: list[Room], doors: list[Door], stairs: list[Stair], without: set[int]) -> nx.MultiGraph:
    g = nx.MultiGraph()
    g.add_nodes_from(r.id for r in rooms)
    g.add_edges_from(d.rooms for d in doors if d.id not in without)
    g.add_edges_from((s.room_from, s.room_to) for s in stairs)
    return g


def detours(rooms: list[Room], doors: list[Door], stairs: list[Stair]) -> dict[int, float]:
    """Per doorway, the shortest way round from one side to the other when it is shut
    (metres, straight lines between doorway centres and stair ends within each room; inf for a
    bridge). Obstacles prefer doorways with long detours: that is what makes a shortcut."""
    g = nx.Graph()
    ports: dict[int, list[tuple[object, tuple[float, float]]]] = {r.id: [] for r in rooms}
    for d in doors:
        a, b = d.rooms
        g.add_edge(("door", d.id, a), ("door", d.id, b), weight=0.0)
        ports[a].append((("door", d.id, a), d.center))
        ports[b].append((("door", d.id, b), d.center))
    for s in stairs:
        lo, hi = ("stair", s.id, s.room_from), ("stair", s.id, s.room_to)
        g.add_edge(lo, hi, weight=float(np.hypot(s.top[0] - s.bottom[0], s.top[2] - s.bottom[2])))
        ports[s.room_from].append((lo, s.bottom[:2]))
        ports[s.room_to].append((hi, s.top[:2]))
    for items in ports.values():
        for i, (u, pu) in enumerate(items):
            for v, pv in items[i + 1:]:
                g.add_edge(u, v, weight=float(np.hypot(pu[0] - pv[0], pu[1] - pv[1])))
    out = {}
    for d in doors:
        a, b = ("door", d.id, d.rooms[0]), ("door", d.id, d.rooms[1])
        g.remove_edge(a, b)
        try:
            out[d.id] = nx.dijkstra_path_length(g, a, b)
        except nx.NetworkXNoPath:
            out[d.id] = float("inf")
        g.add_edge(a, b, weight=0.0)
    return out


def choose_doors(rng: np.random.Generator, rooms: list[Room], doors: list[Door], stairs: list[Stair],
                 mode: str, k: int, n_look: int, k_min: int | None = None,
                 look_min: int | None = None) -> tuple[dict[int, str], list[int]]:
    """({door id: role} for the movable obstacles, door ids of the look-alikes). With `k_min`
    (`look_min`), fewer than `k` (`n_look`) are accepted when the plan has no more suitable
    doorways."""
    k_min = k if k_min is None else k_min
    look_min = n_look if look_min is None else look_min
    order = [doors[i].id for i in rng.permutation(len(doors))]
    detour = detours(rooms, doors, stairs)
    jitter = rng.uniform(0.7, 1.3, len(doors))
    longest_detour_first = sorted(order, key=lambda d: -detour[d] * jitter[d] if np.isfinite(detour[d])
                                  else 0.0)

    def connected(without: set[int]) -> bool:
        return nx.is_connected(_graph(rooms, doors, stairs, without))

    def greedy(taken: set[int], n: int, keep: set[int], ranked: list[int] = order) -> list[int]:
        out: list[int] = []
        for d in ranked:
            if len(out) == n:
                break
            if d not in taken and d not in out and connected(keep | set(out) | {d}):
                out.append(d)
        return out

    if mode == "non-blocking":
        shortcut = greedy(set(), k, set(), longest_detour_first)
        if len(shortcut) < k_min:
            raise Retry("not enough doorways with a detour")
        look = greedy(set(shortcut), n_look, set(shortcut), longest_detour_first)
        if len(look) < look_min:
            raise Retry("no doorway to spare for a look-alike")
        return {d: "shortcut" for d in shortcut}, look
    look = greedy(set(), n_look, set(), longest_detour_first)
    if len(look) < look_min:
        raise Retry("no doorway to spare for a look-alike")
    n_short = 0 if mode == "blocking" else int(rng.integers(1, k))
    shortcut = greedy(set(look), n_short, set(look), longest_detour_first)
    bridges = [d for d in order if d not in look and d not in shortcut and not connected(set(look) | {d})]
    n_block = min(k - len(shortcut), len(bridges))
    if len(shortcut) + n_block < k_min or (mode == "mixed" and not (shortcut and n_block)):
        raise Retry("not enough doorways with a detour or that are the only way into a region")
    roles = {d: "shortcut" for d in shortcut}
    roles.update({d: "only-way" for d in bridges[:n_block]})
    return roles, look


# kind -> (along-the-wall size relative to the doorway width, depth, height) in metres. The
# along size leaves under 0.1 m each side, so no agent wider than 0.2 m slips past.
def _size(rng: np.random.Generator, kind: str, width: float, ceiling: float) -> tuple[float, float, float]:
    u = rng.uniform
    if kind == "ball":
        d = u(max(0.5, width - 0.3), min(0.8, width - 0.05))
        return d, d, d
    along = u(width - 0.2, width - 0.05)
    return {"carton": (along, u(0.4, 0.6), u(0.4, 0.8)),
            "screen": (u(width - 0.15, width - 0.05), u(0.25, 0.35), u(1.1, 1.4)),
            "trolley": (along, u(0.5, 0.7), u(0.85, 1.0)),
            "storage box": (along, u(0.4, 0.6), u(0.5, 0.8)),
            "heavy cabinet": (along, u(0.4, 0.55), u(0.8, 1.0)),
            "pillar": (min(along, 0.6), u(0.45, 0.6), ceiling)}[kind]


def make_obstacle(rng: np.random.Generator, door: Door, rooms: list[Room], floor: Floor, kind: str,
                  role: str, instance_id: int) -> Obstacle:
    along, depth, height = (round(float(v), 3) for v in _size(rng, kind, door.width, floor.ceiling - floor.z))
    cx, cy = door.center
    hx, hy = (along / 2, depth / 2) if door.axis == "x" else (depth / 2, along / 2)
    a, b = (rooms[i] for i in door.rooms)
    room = b if a.type == "hallway" else a
    return Obstacle(instance_id, kind, door.floor, room.id,
                    (round(cx - hx, 4), round(cy - hy, 4), floor.z),
                    (round(cx + hx, 4), round(cy + hy, 4), round(floor.z + height, 4)),
                    jitter_colour(rng, kind), 0.0, role != "lookalike",
                    "sphere" if kind == "ball" else "box", door.id, role)


def place_obstacles(rng: np.random.Generator, rooms: list[Room], doors: list[Door], floors: list[Floor],
                    roles: dict[int, str], look: list[int], next_id: int) -> list[Obstacle]:
    """Obstacles of random kinds in the doorways `choose_doors` picked."""
    out = []
    for d, role in sorted(roles.items()):
        kind = OBSTACLES[int(rng.integers(len(OBSTACLES)))]
        out.append(make_obstacle(rng, doors[d], rooms, floors[doors[d].floor], kind, role, next_id + len(out)))
    for d in sorted(look):
        kind = LOOKALIKES[int(rng.integers(len(LOOKALIKES)))]
        out.append(make_obstacle(rng, doors[d], rooms, floors[doors[d].floor], kind, "lookalike",
                                 next_id + len(out)))
    return out
