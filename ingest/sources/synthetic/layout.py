"""Floor plans: a rectangle footprint cut into rooms by recursive (guillotine) splits, an optional
full-length hallway, room types, doorways joining the rooms into a connected plan, stairs in the
hallway, and the structural boxes (walls with door gaps, floors, ceilings, steps, railings).
"""
from __future__ import annotations

import math

import networkx as nx
import numpy as np

from .categories import ROOM_TYPES
from .model import Door, Floor, Rect, Room, Stair, Surface

MIN_SIDE = 2.2          # smallest room side (wall centre lines), metres
MIN_AREA = 6.5
HALL_WIDTH = (1.3, 1.6)
STAIR_HALL_WIDTH = 2.3  # a hallway that holds a 1 m flight keeps 1.2 m free beside it
STAIR_WIDTH = 1.0
TREAD, MAX_RISE = 0.26, 0.185
SLAB = 0.2
DOOR_MARGIN = 0.25      # from a doorway to the nearest wall corner
OPEN_TYPES = {"living room", "dining room", "kitchen", "hallway", "study"}
GROUND_TYPES = ["living room", "kitchen", "bedroom", "bathroom", "dining room", "bedroom", "study",
                "bedroom", "bathroom"]
UPPER_TYPES = ["bedroom", "bathroom", "bedroom", "study", "bedroom", "bedroom", "bathroom",
               "bedroom", "study"]


class Retry(Exception):
    """This random draw cannot make a valid plan; the generator draws again."""


def _q(v: float, step: float = 0.05) -> float:
    return round(round(v / step) * step, 4)


def footprint_size(rng: np.random.Generator, counts: list[int], hallway: bool, floors: int,
                   ceiling: float) -> tuple[float, float, float]:
    """(length along x, depth along y, hallway width); the hallway runs along x."""
    rooms = max(counts) - (1 if hallway else 0)
    area = float(sum(rng.uniform(9.0, 15.0) for _ in range(rooms)))
    aspect = rng.uniform(1.2, 1.7)
    hall_w = 0.0
    if hallway:
        hall_w = STAIR_HALL_WIDTH if floors > 1 else _q(rng.uniform(*HALL_WIDTH))
    length = math.sqrt(area * aspect)
    depth = area / length
    if hallway:
        depth = max(depth, 2 * 2.6) + hall_w
        length = max(length, (rooms / 2 + 0.5) * MIN_SIDE)
    if floors > 1:
        run = stair_steps(ceiling + SLAB) * TREAD
        length = max(length, run + 4.0 if floors == 2 else 2 * run + 3.6)
    return _q(length, 0.1), _q(depth, 0.1), hall_w


def stair_steps(height: float) -> int:
    return math.ceil(height / MAX_RISE)


def split(rng: np.random.Generator, rect: Rect, n: int) -> list[Rect]:
    """Cut `rect` into `n` cells by recursive splits across the longer side."""
    if n == 1:
        return [rect]
    x0, y0, x1, y1 = rect
    w, h = x1 - x0, y1 - y0
    n1 = n // 2 if rng.random() < 0.5 else n - n // 2
    axes = ["x", "y"] if w >= h else ["y", "x"]
    if max(w, h) / min(w, h) < 1.25 and rng.random() < 0.5:
        axes.reverse()
    for axis in axes:
        length, other = (w, h) if axis == "x" else (h, w)
        if other < MIN_SIDE:
            continue
        lo_pos, hi_pos = _min_len(n1, other), length - _min_len(n - n1, other)
        if lo_pos > hi_pos:
            continue
        pos = float(np.clip(length * (n1 / n + rng.normal(0, 0.07)), lo_pos, hi_pos))
        pos = min(max(_q(pos), math.ceil(lo_pos / 0.05) * 0.05), math.floor(hi_pos / 0.05) * 0.05)
        if axis == "x":
            a, b = (x0, y0, _q(x0 + pos), y1), (_q(x0 + pos), y0, x1, y1)
        else:
            a, b = (x0, y0, x1, _q(y0 + pos)), (x0, _q(y0 + pos), x1, y1)
        return split(rng, a, n1) + split(rng, b, n - n1)
    raise Retry(f"cannot split {rect} into {n} rooms")


def _min_len(k: int, other: float) -> float:
    """Shortest side along the cut for a part of `k` rooms whose other side is `other`: every
    room keeps MIN_SIDE and MIN_AREA, and a part still to be cut needs 2 MIN_SIDE one way."""
    need = max(MIN_SIDE, k * MIN_AREA / other)
    return max(need, 2 * MIN_SIDE) if k > 1 and other < 2 * MIN_SIDE else need


def room_types(rng: np.random.Generator, cells: list[Rect], level: int) -> list[str]:
    """Living room in the largest cell, bathrooms in the smallest, the rest shuffled."""
    n = len(cells)
    wanted = (GROUND_TYPES if level == 0 else UPPER_TYPES)[:n]
    by_area = sorted(range(n), key=lambda i: -(cells[i][2] - cells[i][0]) * (cells[i][3] - cells[i][1]))
    types = [""] * n
    if "living room" in wanted:
        types[by_area.pop(0)] = "living room"
        wanted.remove("living room")
    while "bathroom" in wanted:
        types[by_area.pop()] = "bathroom"
        wanted.remove("bathroom")
    for i, t in zip(by_area, [wanted[k] for k in rng.permutation(len(wanted))]):
        types[i] = t
    return types


def name_rooms(rooms: list[Room]) -> None:
    counts = {t: sum(r.type == t for r in rooms) for t in ROOM_TYPES}
    seen: dict[str, int] = {}
    for r in rooms:
        seen[r.type] = seen.get(r.type, 0) + 1
        r.name = r.type if counts[r.type] == 1 else f"{r.type} {seen[r.type]}"


def plan_rooms(rng: np.random.Generator, counts: list[int], hallway: bool, length: float,
               depth: float, hall_w: float, t: float) -> tuple[list[Room], Rect | None]:
    """Cells and types of every floor; returns the rooms and the hallway cell."""
    rooms: list[Room] = []
    hall = None
    if hallway:
        y0 = _q(rng.uniform(2.6, depth - hall_w - 2.6)) if depth - hall_w > 5.2 else _q((depth - hall_w) / 2)
        hall = (0.0, y0, length, _q(y0 + hall_w))
    for level, n in enumerate(counts):
        if hall is None:
            cells = split(rng, (0.0, 0.0, length, depth), n)
        else:
            band_a, band_b = (0.0, 0.0, length, hall[1]), (0.0, hall[3], length, depth)
            m = n - 1
            na = int(np.clip(round(m * hall[1] / (depth - hall_w)), 1, m - 1)) if m > 1 else 1
            cells = split(rng, band_a, na) + (split(rng, band_b, m - na) if m > na else [])
        types = room_types(rng, cells, level)
        if hall is not None:
            cells, types = [hall] + cells, ["hallway"] + types
        for cell, typ in zip(cells, types):
            h = t / 2
            bounds = (cell[0] + h, cell[1] + h, cell[2] - h, cell[3] - h)
            rooms.append(Room(len(rooms), level, typ, typ, tuple(round(v, 4) for v in bounds), cell))
    name_rooms(rooms)
    return rooms, hall


def plan_stairs(rooms: list[Room], floors: list[Floor], hall: Rect, rng: np.random.Generator,
                t: float) -> list[Stair]:
    """Flights along the hallway walls, floor l -> l + 1, rising along +x."""
    halls = {r.floor: r for r in rooms if r.type == "hallway"}
    stairs = []
    for level in range(len(floors) - 1):
        height = floors[level + 1].z - floors[level].z
        n = stair_steps(height)
        run = n * TREAD
        hx0, hy0, hx1, hy1 = halls[level].bounds
        if len(floors) == 2:      # at one end, so the rest of that wall can take doorways
            a = _q(hx0 + 1.0) if rng.random() < 0.5 else _q(hx1 - 1.0 - run)
        else:
            a = _q(hx0 + 1.0) if level % 2 == 0 else _q(hx1 - 1.0 - run)
        side = level % 2
        ys = (hy0, hy0 + STAIR_WIDTH) if side == 0 else (hy1 - STAIR_WIDTH, hy1)
        ym = (ys[0] + ys[1]) / 2
        stairs.append(Stair(level, level, level + 1, (a, ys[0], round(a + run, 4), ys[1]), (1.0, 0.0),
                            n, height / n, TREAD, (round(a - 0.45, 4), ym, floors[level].z),
                            (round(a + run + 0.45, 4), ym, floors[level + 1].z),
                            halls[level].id, halls[level + 1].id))
    return stairs


def _shared_walls(rooms: list[Room]) -> list[tuple[int, int, str, float, float, float]]:
    """(room a, room b, axis the wall runs along, line coordinate, start, end) per shared wall."""
    out = []
    for i, a in enumerate(rooms):
        for b in rooms[i + 1:]:
            if a.floor != b.floor:
                continue
            (ax0, ay0, ax1, ay1), (bx0, by0, bx1, by1) = a.cell, b.cell
            for line in ({ax1, ax0} & {bx0, bx1}):
                if (line == ax1 and line == bx0) or (line == ax0 and line == bx1):
                    s0, s1 = max(ay0, by0), min(ay1, by1)
                    if s1 - s0 > 1e-6:
                        out.append((a.id, b.id, "y", line, s0, s1))
            for line in ({ay1, ay0} & {by0, by1}):
                if (line == ay1 and line == by0) or (line == ay0 and line == by1):
                    s0, s1 = max(ax0, bx0), min(ax1, bx1)
                    if s1 - s0 > 1e-6:
                        out.append((a.id, b.id, "x", line, s0, s1))
    return out


def _free_intervals(lo: float, hi: float, blocked: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out = [(lo, hi)]
    for b0, b1 in blocked:
        out = [piece for s, e in out for piece in ((s, min(e, b0)), (max(s, b1), e))
               if piece[1] - piece[0] > 1e-6]
    return out


def plan_doors(rng: np.random.Generator, rooms: list[Room], stairs: list[Stair], t: float,
               p_extra: float, p_double: float) -> list[Door]:
    """A spanning tree of doorways (every hallway neighbour opens onto the hallway), then extra
    doorways (loops) and second openings on long walls between open rooms."""
    forbidden: list[tuple[int, str, float, float, float]] = []  # floor, axis, line, lo, hi
    for s in stairs:
        x0, y0, x1, y1 = s.footprint
        hall = rooms[s.room_from].cell
        line = hall[1] if abs(y0 - rooms[s.room_from].bounds[1]) < 1e-6 else hall[3]
        for level in (s.floor_from, s.floor_to):
            forbidden.append((level, "x", line, x0 - 0.3, x1 + 0.3))
    walls = _shared_walls(rooms)
    doors: list[Door] = []
    used: dict[tuple[int, str, float], list[tuple[float, float]]] = {}

    def spans(wall: tuple[int, int, str, float, float, float], width: float) -> list[tuple[float, float]]:
        """Intervals where the centre of a doorway of `width` may go on this wall."""
        a, b, axis, line, s0, s1 = wall
        key = (rooms[a].floor, axis, line)
        blocked = [(lo, hi) for f, ax, ln, lo, hi in forbidden if (f, ax, ln) == key]
        blocked += [(lo - 0.6, hi + 0.6) for lo, hi in used.get(key, [])]
        span = _free_intervals(s0 + t / 2 + DOOR_MARGIN, s1 - t / 2 - DOOR_MARGIN, blocked)
        return [(s + width / 2, e - width / 2) for s, e in span if e - s >= width]

    def add(wall: tuple[int, int, str, float, float, float]) -> bool:
        a, b, axis, line, s0, s1 = wall
        level = rooms[a].floor
        width = _q(rng.uniform(0.8, 1.0))
        key = (level, axis, line)
        centres = spans(wall, width)
        if not centres:
            return False
        lens = np.array([e - s + 1e-3 for s, e in centres])
        k = int(rng.choice(len(centres), p=lens / lens.sum()))
        c = float(np.clip(_q(rng.uniform(*centres[k])), *centres[k]))
        used.setdefault(key, []).append((c - width / 2, c + width / 2))
        center = (line, c) if axis == "y" else (c, line)
        doors.append(Door(len(doors), level, (a, b), (round(center[0], 4), round(center[1], 4)), axis,
                          width, _q(rng.uniform(2.0, 2.1))))
        return True

    for level in sorted({r.floor for r in rooms}):
        ids = [r.id for r in rooms if r.floor == level]
        g = nx.Graph()
        g.add_nodes_from(ids)
        for k, w in enumerate(walls):
            a, b = w[0], w[1]
            if rooms[a].floor != level or not spans(w, 1.0):
                continue
            types = (rooms[a].type, rooms[b].type)
            weight = rng.uniform(0, 0.1) if "hallway" in types else 1 + rng.random()
            # bathrooms open onto one room where they can (no walking through them)
            g.add_edge(a, b, weight=weight + (3.0 if "bathroom" in types else 0.0), wall=k)
        if not nx.is_connected(g):
            raise Retry("rooms cannot all be joined by doorways")
        tree = nx.minimum_spanning_tree(g)
        for _a, _b, d in sorted(tree.edges(data=True), key=lambda e: e[2]["wall"]):
            if not add(walls[d["wall"]]):
                raise Retry("no room for a doorway")
        for a, b, d in sorted(g.edges(data=True), key=lambda e: e[2]["wall"]):
            wall = walls[d["wall"]]
            types = {rooms[a].type, rooms[b].type}
            if not tree.has_edge(a, b) and "bathroom" not in types and rng.random() < p_extra:
                add(wall)
            # a second opening on a long wall (living room to kitchen, a bedroom's second door)
            p2 = p_double if types <= OPEN_TYPES else p_double / 2
            if "bathroom" not in types and wall[5] - wall[4] > 3.0 and rng.random() < p2:
                add(wall)
    doors.sort(key=lambda d: (d.floor, d.rooms, d.center))
    for i, d in enumerate(doors):
        d.id = i
    return doors


def subtract(rect: Rect, hole: Rect) -> list[Rect]:
    """`rect` minus an axis-aligned `hole`, as up to four rectangles."""
    x0, y0, x1, y1 = rect
    hx0, hy0, hx1, hy1 = max(x0, hole[0]), max(y0, hole[1]), min(x1, hole[2]), min(y1, hole[3])
    if hx0 >= hx1 or hy0 >= hy1:
        return [rect]
    parts = [(x0, y0, x1, hy0), (x0, hy1, x1, y1), (x0, hy0, hx0, hy1), (hx1, hy0, x1, hy1)]
    return [p for p in parts if p[2] - p[0] > 1e-6 and p[3] - p[1] > 1e-6]


def build_structure(rooms: list[Room], doors: list[Door], stairs: list[Stair], floors: list[Floor],
                    footprint: Rect, t: float) -> list[Surface]:
    out: list[Surface] = []
    h = t / 2
    for fl in floors:
        lines: dict[tuple[str, float], list[tuple[float, float]]] = {}
        for r in rooms:
            if r.floor != fl.level:
                continue
            x0, y0, x1, y1 = r.cell
            for key, seg in ((("x", y0), (x0, x1)), (("x", y1), (x0, x1)), (("y", x0), (y0, y1)),
                             (("y", x1), (y0, y1))):
                lines.setdefault(key, []).append(seg)
        for (axis, line), segs in sorted(lines.items()):
            gaps = sorted((d.center[0 if axis == "x" else 1] - d.width / 2,
                           d.center[0 if axis == "x" else 1] + d.width / 2, d.height)
                          for d in doors if d.floor == fl.level and d.axis == axis
                          and abs(d.center[1 if axis == "x" else 0] - line) < 1e-6)
            for s, e in _merge(segs):
                for a, b in _free_intervals(s - h, e + h, [(g0, g1) for g0, g1, _ in gaps]):
                    out.append(_wall(fl.level, axis, line, a, b, fl.z, fl.ceiling, h))
            for g0, g1, height in gaps:   # lintel above each doorway
                out.append(_wall(fl.level, axis, line, g0, g1, fl.z + height, fl.ceiling, h))
        # floors per room (so each room type has its own floor colour) and under doorways
        holes = [s.footprint for s in stairs if s.floor_to == fl.level]
        for r in rooms:
            if r.floor == fl.level:
                pieces = [r.bounds]
                for hole in holes:
                    pieces = [p for q in pieces for p in subtract(q, hole)]
                out += [Surface("floor", fl.level, (p[0], p[1], fl.z - 0.1), (p[2], p[3], fl.z)) for p in pieces]
        for d in doors:
            if d.floor == fl.level:
                cx, cy = d.center
                dx, dy = (d.width / 2, h) if d.axis == "x" else (h, d.width / 2)
                out.append(Surface("floor", fl.level, (cx - dx, cy - dy, fl.z - 0.1), (cx + dx, cy + dy, fl.z)))
        above = [s.footprint for s in stairs if s.floor_from == fl.level]
        pieces = [(footprint[0] - h, footprint[1] - h, footprint[2] + h, footprint[3] + h)]
        for hole in above:
            pieces = [p for q in pieces for p in subtract(q, hole)]
        top = fl.ceiling + (SLAB / 2 if fl.level < len(floors) - 1 else SLAB)
        out += [Surface("ceiling", fl.level, (p[0], p[1], fl.ceiling), (p[2], p[3], top)) for p in pieces]
    for s in stairs:
        x0, y0, x1, y1 = s.footprint
        z = floors[s.floor_from].z
        for k in range(s.steps):
            out.append(Surface("stairs", s.floor_from, (x0 + k * s.tread, y0, z),
                               (x0 + (k + 1) * s.tread, y1, z + (k + 1) * s.rise)))
        # railing on the upper floor round the open sides of the stairwell (the top end is open)
        zu = floors[s.floor_to].z
        hall_y = rooms[s.room_to].bounds
        inner = y1 if abs(y0 - hall_y[1]) < 1e-6 else y0
        out.append(Surface("railing", s.floor_to, (x0, inner - 0.025, zu), (x1, inner + 0.025, zu + 1.0)))
        out.append(Surface("railing", s.floor_to, (x0, y0, zu), (x0 + 0.05, y1, zu + 1.0)))
    return out


def _merge(segs: list[tuple[float, float]]) -> list[tuple[float, float]]:
    out: list[list[float]] = []
    for s, e in sorted(segs):
        if out and s <= out[-1][1] + 1e-6:
            out[-1][1] = max(out[-1][1], e)
        else:
            out.append([s, e])
    return [(s, e) for s, e in out]


def _wall(level: int, axis: str, line: float, a: float, b: float, z0: float, z1: float,
          h: float) -> Surface:
    if axis == "x":
        return Surface("wall", level, (a, line - h, z0), (b, line + h, z1))
    return Surface("wall", level, (line - h, a, z0), (line + h, b, z1))
