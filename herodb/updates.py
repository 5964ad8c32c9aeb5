"""Typed, batched updates of one scene version (`Database.update`, docs/store.md).

Every op is checked before anything changes (errors name `ops[i].field`); then the ops are
applied in order to the current version's graph, and what they imply is recomputed locally in
the same commit:
- room membership of a moved or added object (the room polygon of its floor containing its
  centre; `contains` edges follow from it, as on every write);
- the floor map: the object's footprint (cells whose centre lies in its bbox) is cleared from
  the occupancy where it was and marked where it is; navigable cells within the robot radius of
  the new footprint are cleared, freed cells become navigable again where they are free and no
  occupied cell is within the robot radius; nav edges that saw through the new footprint
  before and do not now are dropped;
- the obstacle's interactive nav node: kept at its footprint's centre and joined to waypoints
  by the ingest's own rule (`planner.traversability.join_candidate`, footprint padded by the
  robot radius and a cell), removed when the object is fixed or gone.
- a blocked disc (`block_nav` with centre and radius): the nav edges whose segment meets it
  dropped, its navigable cells cleared, both remembered in the version's params
  (`blocked_regions`) until `unblock_nav` lifts the block and restores them.
Scenes without a floor map (built from a connectivity graph) take the ops that need no raster
(disc blocks act on edges by geometry); the others are refused with FailedPrecondition.
The ops run on a whole graph or on the part of a version they can read or change
(`herodb.neighbourhood`, what `Database.update` loads): the same code either way.
"""
from __future__ import annotations

import itertools
import math
import operator
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from scipy import ndimage
from skimage import morphology
from skimage.measure import points_in_poly

from herodb.errors import FailedPrecondition, InvalidArgument, NotFound
from herodb.model import Edge, NavNode, Object, SceneGraph
from planner.costs import interaction_cost
from planner.navgraph import NavGraph
from planner.traversability import Candidate, join_candidate, line_of_sight

# op -> (required fields, optional fields)
OPS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "move_object": (("object_id",), ("centroid", "bbox_min", "bbox_max")),
    "set_movable": (("object_id", "movable"), ("score", "source")),
    "add_object": (("label", "bbox_min", "bbox_max"), ("room_id", "floor_id", "caption",
                                                        "movable", "centroid")),
    "remove_object": (("object_id",), ()),
    "set_label": (("object_id",), ("label", "caption")),
    # a nav edge (src, dst), or a disc (centre [x, y] or [x, y, z], radius; floor_id?)
    "block_nav": ((), ("src", "dst", "centre", "radius", "floor_id")),
    "unblock_nav": ((), ("src", "dst", "centre", "radius", "floor_id")),
}
NAV_KINDS = ("nav", "stairs", "interacts")
SOURCES = ("interaction", "verifier", "user", "client", "prior", "text", "clip", "vlm",
           "ground_truth")
ROBOT_RADIUS = 0.2          # the ingest's defaults, used when the version's params lack them
JOIN_RADIUS = 2.0


@dataclass(frozen=True)
class Op:
    index: int
    kind: str
    args: dict[str, Any]


def _err(i: int, field: str, message: str) -> InvalidArgument:
    return InvalidArgument(message, field=f"ops[{i}].{field}")


def parse_ops(ops: Any) -> list[Op]:
    """Check the shape and types of every op; nothing is looked up in the scene yet."""
    if not isinstance(ops, (list, tuple)) or not ops:
        raise InvalidArgument("ops must be a non-empty list of op objects", field="ops")
    out = []
    for i, raw in enumerate(ops):
        if not isinstance(raw, dict):
            raise InvalidArgument(f"expected an object, got {type(raw).__name__}",
                                  field=f"ops[{i}]")
        kind = raw.get("op")
        if kind not in OPS:
            raise _err(i, "op", f"unknown op {kind!r}; one of {', '.join(OPS)}")
        required, optional = OPS[kind]
        extra = sorted(set(raw) - {"op", *required, *optional})
        if extra:
            raise _err(i, extra[0], f"{kind} takes no field {extra[0]!r}; fields: "
                                    f"{', '.join(required + optional)}")
        args = {}
        for name in required + optional:
            if name not in raw or raw[name] is None:
                if name in required:
                    raise _err(i, name, f"{kind} needs {name!r}")
                continue
            args[name] = _typed(i, name, raw[name])
        if kind == "move_object" and ("centroid" in args) == ("bbox_min" in args):
            raise _err(i, "centroid", "give a new centroid, or bbox_min and bbox_max")
        if ("bbox_min" in args) != ("bbox_max" in args):
            raise _err(i, "bbox_max" if "bbox_min" in args else "bbox_min",
                       "bbox_min and bbox_max go together")
        if "bbox_min" in args and not (np.asarray(args["bbox_min"]) <=
                                       np.asarray(args["bbox_max"])).all():
            raise _err(i, "bbox_max", "bbox_max must be >= bbox_min in every axis")
        if kind in ("block_nav", "unblock_nav"):
            _check_nav_target(i, kind, args)
        if kind == "set_label" and not ({"label", "caption"} & set(args)):
            raise _err(i, "label", "set_label needs a label or a caption")
        out.append(Op(i, kind, args))
    return out


def _check_nav_target(i: int, kind: str, args: dict) -> None:
    edge, disc = {"src", "dst"} & set(args), {"centre", "radius"} & set(args)
    if edge and disc or not (edge or disc):
        raise _err(i, "centre" if disc else "src",
                   f"{kind} takes a nav edge (src and dst) or a disc (centre and radius)")
    for group in (("src", "dst"), ("centre", "radius")):
        missing = [f for f in group if f not in args]
        if set(group) & set(args) and missing:
            raise _err(i, missing[0], f"{kind} needs {missing[0]!r} too")
    if edge and "floor_id" in args:
        raise _err(i, "floor_id", "floor_id goes with a disc (centre and radius)")


def _typed(i: int, name: str, value: Any) -> Any:
    if name in ("object_id", "room_id", "floor_id", "src", "dst"):
        if isinstance(value, bool):
            raise _err(i, name, f"expected an integer id, got {value!r}")
        try:
            return operator.index(value)
        except TypeError:
            raise _err(i, name, f"expected an integer id, got {value!r}") from None
    if name == "movable":
        if not isinstance(value, bool):
            raise _err(i, name, f"expected true or false, got {value!r}")
        return value
    if name == "centre":
        try:
            v = [float(x) for x in value]
        except (TypeError, ValueError):
            raise _err(i, name, f"expected [x, y] or [x, y, z], got {value!r}") from None
        if len(v) not in (2, 3) or not all(math.isfinite(x) for x in v):
            raise _err(i, name, f"expected 2 or 3 finite numbers, got {value!r}")
        return v
    if name == "radius":
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                math.isfinite(value) and value > 0):
            raise _err(i, name, f"expected a positive number of metres, got {value!r}")
        return float(value)
    if name in ("centroid", "bbox_min", "bbox_max"):
        try:
            v = [float(x) for x in value]
        except (TypeError, ValueError):
            raise _err(i, name, f"expected [x, y, z], got {value!r}") from None
        if len(v) != 3 or not all(math.isfinite(x) for x in v):
            raise _err(i, name, f"expected 3 finite numbers, got {value!r}")
        return v
    if name == "score":
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                0.0 <= float(value) <= 1.0):
            raise _err(i, name, f"expected a number in [0, 1], got {value!r}")
        return float(value)
    if name == "source":
        if value not in SOURCES:
            raise _err(i, name, f"unknown source {value!r}; one of {', '.join(SOURCES)}")
        return value
    if not isinstance(value, str) or len(value) > 1000:      # label, caption
        raise _err(i, name, "expected a string of at most 1000 characters")
    return value


def robot_and_join_radius(params: dict) -> tuple[float, float]:
    """The robot radius and the join radius of a version (its navigation params)."""
    nav = params.get("navigation", {}) if isinstance(params, dict) else {}
    return (float(nav.get("robot_radius") or ROBOT_RADIUS),
            float(nav.get("join_radius") or JOIN_RADIUS))


class World:
    """A graph being edited by a batch of ops: the whole version, or the part of it the ops
    can read and change (`herodb.neighbourhood`); `new_id()` gives the version's next free
    node id."""

    def __init__(self, graph: SceneGraph, params: dict,
                 new_id: Callable[[], int] | None = None) -> None:
        self.g, self.params = graph, params
        self.robot_radius, self.join_radius = robot_and_join_radius(params)
        self.new_id = new_id or itertools.count(1 + max(
            [0] + [x.id for layer in (graph.buildings, graph.floors, graph.rooms,
                                      graph.objects, graph.navnodes, graph.frames)
                   for x in layer])).__next__
        self.changed: set[int] = set()
        self.new_text: set[int] = set()     # objects relabelled or added: embedded anew

    # -- lookups ------------------------------------------------------------------------
    def obj(self, op: Op) -> Object:
        oid = op.args["object_id"]
        for o in self.g.objects:
            if o.id == oid:
                return o
        raise NotFound(f"ops[{op.index}].object_id: scene has no object {oid}")

    def floor_map(self, floor_id: int):
        return next((m for m in self.g.floor_maps if m.floor_id == floor_id), None)

    def need_map(self, op: Op, floor_id: int, what: str):
        fm = self.floor_map(floor_id)
        if fm is None:
            raise FailedPrecondition(
                f"ops[{op.index}] ({op.kind}): {what} needs the floor map of floor {floor_id}, "
                "and this scene has none (built from a connectivity graph)")
        return fm

    def interactive_node(self, oid: int) -> NavNode | None:
        return next((n for n in self.g.navnodes if n.kind == "interactive"
                     and n.object_id == oid), None)

    def room_at(self, floor_id: int, xy: np.ndarray) -> int | None:
        for r in self.g.rooms:
            if r.floor_id == floor_id and points_in_poly(xy.reshape(1, 2),
                                                         np.asarray(r.polygon, float))[0]:
                return r.id
        return None

    # -- ops ----------------------------------------------------------------------------
    def apply(self, op: Op) -> None:
        getattr(self, op.kind)(op)

    def move_object(self, op: Op) -> None:
        o = self.obj(op)
        lo, hi = np.asarray(o.bbox_min, float), np.asarray(o.bbox_max, float)
        if "centroid" in op.args:
            shift = np.asarray(op.args["centroid"]) - np.asarray(o.centroid, float)
            new_lo, new_hi, centroid = lo + shift, hi + shift, np.asarray(op.args["centroid"])
        else:
            new_lo, new_hi = np.asarray(op.args["bbox_min"]), np.asarray(op.args["bbox_max"])
            centroid = (new_lo + new_hi) / 2
        node = self.interactive_node(o.id)
        if node is not None:
            self.need_map(op, o.floor_id, "moving an obstacle with an interactive node")
        self._footprint_change(o.floor_id, (lo, hi), (new_lo, new_hi))
        for ps in self.g.points:            # its stored points travel with it
            if ps.node_id == o.id:
                ps.xyz = ps.xyz + (centroid - np.asarray(o.centroid, float)).astype(ps.xyz.dtype)
        o.bbox_min, o.bbox_max, o.centroid = new_lo.tolist(), new_hi.tolist(), centroid.tolist()
        o.room_id = self.room_at(o.floor_id, centroid[:2])
        self.changed.add(o.id)
        if node is not None:
            self._drop_node(node)
            self._add_interactive(op, o)

    def set_movable(self, op: Op) -> None:
        o = self.obj(op)
        movable = op.args["movable"]
        o.movable = movable
        o.movability_score = op.args.get("score", 1.0 if movable else 0.0)
        o.movability_source = op.args.get("source", "user")
        o.interaction_cost = (o.interaction_cost or interaction_cost(o.label or "")
                              ) if movable else None
        self.changed.add(o.id)
        node = self.interactive_node(o.id)
        if not movable and node is not None:
            self._drop_node(node)
        elif movable and node is None:
            self.need_map(op, o.floor_id, "making an obstacle passable")
            self._add_interactive(op, o)

    def add_object(self, op: Op) -> None:
        a = op.args
        lo, hi = np.asarray(a["bbox_min"]), np.asarray(a["bbox_max"])
        centroid = np.asarray(a.get("centroid", (lo + hi) / 2), float)
        floor_id = self._floor_of(op, lo)
        room_id = a.get("room_id")
        if room_id is None:
            room_id = self.room_at(floor_id, centroid[:2])
        elif not any(r.id == room_id and r.floor_id == floor_id for r in self.g.rooms):
            raise NotFound(f"ops[{op.index}].room_id: no room {room_id} on floor {floor_id}")
        o = Object(self.new_id(), room_id, floor_id, centroid.tolist(), lo.tolist(), hi.tolist(),
                   label=a["label"], caption=a.get("caption"), movable=False,
                   movability_source="user")
        self.g.objects.append(o)
        self.changed.add(o.id)
        self.new_text.add(o.id)
        self._footprint_change(floor_id, None, (lo, hi))
        if a.get("movable"):
            self.set_movable(Op(op.index, "set_movable", {"object_id": o.id, "movable": True}))

    def remove_object(self, op: Op) -> None:
        o = self.obj(op)
        node = self.interactive_node(o.id)
        if node is not None:
            self._drop_node(node)
        self._footprint_change(o.floor_id, (np.asarray(o.bbox_min), np.asarray(o.bbox_max)),
                               None)
        self.g.objects.remove(o)
        self.g.edges = [e for e in self.g.edges if not (
            e.kind == "adjacent" and o.id in (e.src, e.dst))]         # object-object ones
        self.g.points = [ps for ps in self.g.points if ps.node_id != o.id]
        for e in self.g.embeddings:
            keep = e.node_ids != o.id
            e.node_ids, e.vectors = e.node_ids[keep], e.vectors[keep]
        self.changed.add(o.id)

    def set_label(self, op: Op) -> None:
        o = self.obj(op)
        o.label = op.args.get("label", o.label)
        o.caption = op.args.get("caption", o.caption)
        self.changed.add(o.id)
        self.new_text.add(o.id)

    def block_nav(self, op: Op) -> None:
        if "centre" in op.args:
            self._block_disc(op)
            return
        a, b = op.args["src"], op.args["dst"]
        before = len(self.g.edges)
        self.g.edges = [e for e in self.g.edges if not (
            e.kind in NAV_KINDS and {e.src, e.dst} == {a, b})]
        if len(self.g.edges) == before:
            raise NotFound(f"ops[{op.index}]: no nav edge between {a} and {b}")
        self.changed |= {a, b}

    def unblock_nav(self, op: Op) -> None:
        if "centre" in op.args:
            self._unblock_disc(op)
            return
        a, b = op.args["src"], op.args["dst"]
        nodes = {n.id: n for n in self.g.navnodes}
        for name, nid in (("src", a), ("dst", b)):
            if nid not in nodes:
                raise NotFound(f"ops[{op.index}].{name}: no nav node {nid}")
        if any({e.src, e.dst} == {a, b} for e in self.g.edges):
            raise FailedPrecondition(f"ops[{op.index}]: nodes {a} and {b} are already joined")
        na, nb = nodes[a], nodes[b]
        kind = "interacts" if "interactive" in (na.kind, nb.kind) else (
            "nav" if na.floor_id == nb.floor_id else "stairs")
        length = float(np.linalg.norm([na.x - nb.x, na.y - nb.y, na.z - nb.z]))
        self.g.edges.append(Edge(a, b, kind, length))
        self.changed |= {a, b}

    def _block_disc(self, op: Op) -> None:
        """Drop every nav edge of the floor whose segment meets the disc and clear the disc's
        navigable cells; both are remembered in the version's params (`blocked_regions`) so
        that `unblock_nav` can restore them."""
        floor, centre, radius = self._disc(op)
        nodes = {n.id: n for n in self.g.navnodes}
        dropped, keep = [], []
        for e in self.g.edges:
            ends = (nodes.get(e.src), nodes.get(e.dst))
            if (e.kind in NAV_KINDS and None not in ends and floor in (ends[0].floor_id,
                                                                        ends[1].floor_id)
                    and segment_meets_disc(_xy(ends[0]), _xy(ends[1]), centre, radius)):
                dropped.append([e.src, e.dst, e.kind, e.length, e.cost, e.via_object])
                self.changed |= {e.src, e.dst}
            else:
                keep.append(e)
        cells: list[int] = []
        fm = self.floor_map(floor)
        if fm is not None:
            inside = _disc_cells(fm, centre, radius)
            cells = np.flatnonzero(inside & fm.navigable).tolist()
            fm.navigable = fm.navigable & ~inside
            self.changed.add(floor)
        if not dropped and not cells:
            raise FailedPrecondition(f"ops[{op.index}]: the disc of radius {radius} m at "
                                     f"{centre.tolist()} on floor {floor} blocks no nav edge "
                                     "and no navigable cell")
        self.g.edges = keep
        self.params["blocked_regions"] = blocked_regions(self.params) + [{
            "floor_id": floor, "centre": centre.tolist(), "radius": radius,
            "edges": dropped, "cells": cells}]

    def _unblock_disc(self, op: Op) -> None:
        """Lift every block of the floor whose centre lies in the disc: its cells (those it
        cleared, less what footprints have taken since, plus what freed footprints gave it)
        become navigable again unless another block covers them, its edges come back where
        both ends still exist, no other block lies across them and (with a floor map) the
        line of sight holds. What another block still covers passes to that block."""
        floor, centre, radius = self._disc(op)
        regions = blocked_regions(self.params)
        lifted = [b for b in regions if b["floor_id"] == floor and
                  np.hypot(*(np.asarray(b["centre"]) - centre)) <= radius + 1e-9]
        if not lifted:
            raise NotFound(f"ops[{op.index}].centre: no blocked region of floor {floor} has "
                           f"its centre within {radius} m of {centre.tolist()}")
        rest = [b for b in regions if b not in lifted]
        fm = self.floor_map(floor)
        if fm is not None:
            self._restore_cells(fm, lifted, rest)
        nodes = {n.id: n for n in self.g.navnodes}
        joined = {frozenset((e.src, e.dst)) for e in self.g.edges}
        for row in (r for b in lifted for r in b["edges"]):
            e = Edge(*row)
            if e.src not in nodes or e.dst not in nodes or frozenset((e.src, e.dst)) in joined:
                continue
            a, b = _xy(nodes[e.src]), _xy(nodes[e.dst])
            other = next((x for x in rest if x["floor_id"] == floor and segment_meets_disc(
                a, b, np.asarray(x["centre"]), x["radius"])), None)
            if other is not None:
                other["edges"].append(row)
            elif fm is None or line_of_sight(a, b, fm.navigable, fm.resolution, fm.origin):
                self.g.edges.append(e)
                joined.add(frozenset((e.src, e.dst)))
                self.changed |= {e.src, e.dst}
        if rest:
            self.params["blocked_regions"] = rest
        else:
            self.params.pop("blocked_regions", None)

    def _restore_cells(self, fm, lifted: list[dict], rest: list[dict]) -> None:
        nav = fm.navigable.copy().reshape(-1)
        others = [(b, _disc_cells(fm, np.asarray(b["centre"]), b["radius"]).reshape(-1))
                  for b in rest if b["floor_id"] == fm.floor_id]
        for cell in sorted({c for b in lifted for c in b["cells"]}):
            holder = next((b for b, mask in others if mask[cell]), None)
            if holder is not None:
                holder["cells"] = sorted(set(holder["cells"]) | {cell})
            else:
                nav[cell] = True
        fm.navigable = nav.reshape(fm.navigable.shape)
        self.changed.add(fm.floor_id)

    def _disc(self, op: Op) -> tuple[int, np.ndarray, float]:
        floor = disc_floor(op, [(f.id, f.z_floor, f.z_ceiling) for f in self.g.floors])
        if floor is None:
            raise _err(op.index, "floor_id", "the disc's floor is ambiguous: give floor_id, "
                                             "or a centre [x, y, z]")
        if not any(f.id == floor for f in self.g.floors):
            raise NotFound(f"ops[{op.index}].floor_id: no floor {floor}")
        return floor, np.asarray(op.args["centre"][:2], float), op.args["radius"]

    # -- derived structure --------------------------------------------------------------
    def _floor_of(self, op: Op, lo: np.ndarray) -> int:
        if "floor_id" in op.args:
            if not any(f.id == op.args["floor_id"] for f in self.g.floors):
                raise NotFound(f"ops[{op.index}].floor_id: no floor {op.args['floor_id']}")
            return op.args["floor_id"]
        if "room_id" in op.args:
            room = next((r for r in self.g.rooms if r.id == op.args["room_id"]), None)
            if room is None:
                raise NotFound(f"ops[{op.index}].room_id: no room {op.args['room_id']}")
            return room.floor_id
        for f in self.g.floors:
            if f.z_floor - 0.5 <= lo[2] < f.z_ceiling:
                return f.id
        raise _err(op.index, "bbox_min", f"z = {lo[2]} is on no floor of the scene; give "
                                         "floor_id")

    def _footprint_change(self, floor_id: int, old, new) -> None:
        fm = self.floor_map(floor_id)
        if fm is None:
            return
        self.changed.add(floor_id)                 # its floor map row
        robot = self._robot(fm)
        before = fm.navigable.copy()
        occ, nav = fm.occupancy.copy(), fm.navigable.copy()
        footprints = [None if box is None else self._cells(fm, *box) for box in (old, new)]
        # Only cells within the robot radius of a footprint change, and whether they are clear
        # depends on cells within the robot radius of them: the morphology runs on a window
        # of the footprints grown by the robot disc's width plus a cell, not on the raster.
        win = _window([m for m in footprints if m is not None], robot.shape[0])
        o, n = occ[win], nav[win]                  # views: writes land in occ and nav
        lost = np.zeros_like(nav)
        if not o.size:                             # no footprint covers a cell centre
            footprints = [None, None]
        if footprints[0] is not None:
            freed = footprints[0][win]
            zone = ndimage.binary_dilation(freed, robot)
            if fm.static is None:     # walls and objects alike: free only what no cell blocks
                o[freed] = 0
                clear = (o == 0) & ~ndimage.binary_dilation(o == 1, robot)
            else:                     # as the ingest: known, off the structure, clear of objects
                static = fm.static[win]
                o[freed & ~static] = 0
                objects = (o == 1) & ~static
                clear = (o == 0) & ~static & ~ndimage.binary_dilation(objects, robot)
            n[zone] |= clear[zone]
        if footprints[1] is not None:
            taken = footprints[1][win]
            o[taken] = 1
            lost[win] = ndimage.binary_dilation(taken, robot)
            n[lost[win]] = False
        # a blocked disc stays blocked; what it will give back follows the footprints
        for b in blocked_regions(self.params):
            if b["floor_id"] == floor_id:
                inside = _disc_cells(fm, np.asarray(b["centre"]), b["radius"])
                b["cells"] = sorted((set(b["cells"]) - set(np.flatnonzero(lost).tolist()))
                                    | set(np.flatnonzero(inside & nav & ~before).tolist()))
                nav &= ~inside
        fm.occupancy, fm.navigable = occ, nav
        self._drop_blocked_edges(fm, before)

    def _robot(self, fm) -> np.ndarray:
        """The robot's disc in cells (a structuring element): the ingest's
        (`ingest.navigation.navigable_area`), so footprints dilate as a re-ingest would."""
        return morphology.disk(max(1, round(self.robot_radius / fm.resolution))).astype(bool)

    @staticmethod
    def _cells(fm, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Cells whose centre lies in the bbox's x-y extent."""
        h, w = fm.occupancy.shape
        xs = fm.origin[0] + (np.arange(w) + 0.5) * fm.resolution
        ys = fm.origin[1] + (np.arange(h) + 0.5) * fm.resolution
        cols = (xs >= lo[0]) & (xs <= hi[0])
        rows = (ys >= lo[1]) & (ys <= hi[1])
        return rows[:, None] & cols[None, :]

    def _drop_blocked_edges(self, fm, before: np.ndarray) -> None:
        """Nav edges that saw through before the change and are blocked now (only an edge
        whose cells' bounding box meets the changed cells' can be: a segment crosses only
        cells between its ends' cells)."""
        changed = before != fm.navigable
        if not changed.any():
            return
        rows, cols = np.flatnonzero(changed.any(axis=1)), np.flatnonzero(changed.any(axis=0))
        nodes = {n.id: n for n in self.g.navnodes if n.floor_id == fm.floor_id}
        keep = []
        for e in self.g.edges:
            if e.kind == "nav" and e.src in nodes and e.dst in nodes:
                a = np.array([nodes[e.src].x, nodes[e.src].y])
                b = np.array([nodes[e.dst].x, nodes[e.dst].y])
                lo = np.floor((np.minimum(a, b) - fm.origin) / fm.resolution) - 1
                hi = np.floor((np.maximum(a, b) - fm.origin) / fm.resolution) + 1
                args = (fm.resolution, fm.origin)
                if (lo[0] <= cols[-1] and hi[0] >= cols[0] and lo[1] <= rows[-1]
                        and hi[1] >= rows[0] and line_of_sight(a, b, before, *args)
                        and not line_of_sight(a, b, fm.navigable, *args)):
                    self.changed |= {e.src, e.dst}
                    continue
            keep.append(e)
        self.g.edges = keep

    def _drop_node(self, node: NavNode) -> None:
        self.g.navnodes.remove(node)
        self.g.edges = [e for e in self.g.edges if node.id not in (e.src, e.dst)]
        for e in self.g.embeddings:
            keep = e.node_ids != node.id
            e.node_ids, e.vectors = e.node_ids[keep], e.vectors[keep]
        self.changed.add(node.id)

    def _add_interactive(self, op: Op, o: Object) -> None:
        """The obstacle's interactive node, joined by the ingest's rule (none if it joins no
        waypoint, as the ingest keeps no such candidate)."""
        fm = self.floor_map(o.floor_id)
        floor = next(f for f in self.g.floors if f.id == o.floor_id)
        lo, hi = np.asarray(o.bbox_min, float), np.asarray(o.bbox_max, float)
        pad = self.robot_radius + fm.resolution
        cand = Candidate(object_id=o.id, position=np.array([(lo[0] + hi[0]) / 2,
                                                            (lo[1] + hi[1]) / 2, floor.z_floor]),
                         half_extents=(hi[:2] - lo[:2]) / 2 + pad, label=o.label or "",
                         floor=o.floor_id, interaction_cost=o.interaction_cost)
        free = sorted((n for n in self.g.navnodes if n.floor_id == o.floor_id
                       and n.kind == "free"), key=lambda n: n.id)
        if not free:
            return
        graph = NavGraph.from_arrays([n.id for n in free], [[n.x, n.y, n.z] for n in free],
                                     [n.floor_id for n in free], np.zeros((0, 2), np.int64),
                                     kind=["free"] * len(free))
        joins = join_candidate(graph, cand, fm.navigable, fm.resolution, fm.origin,
                               self.join_radius).tolist()
        if not joins:
            return
        node = NavNode(self.new_id(), o.floor_id, float(cand.position[0]),
                       float(cand.position[1]), float(cand.position[2]), kind="interactive",
                       room_id=self.room_at(o.floor_id, cand.position[:2]), object_id=o.id)
        self.g.navnodes.append(node)
        by_id = {n.id: n for n in free}
        for w in joins:
            n = by_id[w]
            length = float(np.linalg.norm([n.x - node.x, n.y - node.y, n.z - node.z]))
            self.g.edges.append(Edge(node.id, w, "interacts", length, via_object=o.id))
        self.changed.add(node.id)


def blocked_regions(params: dict) -> list[dict]:
    """The version's blocked discs: {floor_id, centre [x, y], radius, edges (the nav edges
    the block dropped, as [src, dst, kind, length, cost, via_object]), cells (flat indices
    of the navigable cells it cleared)}."""
    return list(params.get("blocked_regions") or []) if isinstance(params, dict) else []


def disc_floor(op: Op, floors: list[tuple[int, float, float]]) -> int | None:
    """The floor of a disc op: its floor_id, else the floor whose height range holds the
    centre's z, else the only floor; None if that leaves it open."""
    if "floor_id" in op.args:
        return op.args["floor_id"]
    centre = op.args["centre"]
    if len(centre) == 3:
        return next((f for f, lo, hi in floors if lo - 0.5 <= centre[2] < hi), None)
    return floors[0][0] if len(floors) == 1 else None


def segment_meets_disc(a: np.ndarray, b: np.ndarray, centre: np.ndarray, radius: float
                       ) -> bool:
    """Whether the segment a-b (x, y) comes within `radius` of `centre`."""
    ab, ac = b - a, centre - a
    t = float(np.clip(ac @ ab / (ab @ ab), 0.0, 1.0)) if ab @ ab > 0 else 0.0
    return bool(np.hypot(*(a + t * ab - centre)) <= radius)


def _xy(n: NavNode) -> np.ndarray:
    return np.array([n.x, n.y], float)


def _window(masks: list[np.ndarray], element: int) -> tuple[slice, slice]:
    """The raster window holding the cells of `masks` grown by a structuring element's width
    (`element` cells: twice its radius and one) plus one cell; empty if no mask has a cell."""
    pad = element + 1
    rows = np.flatnonzero(np.any([m.any(axis=1) for m in masks], axis=0)) if masks else []
    cols = np.flatnonzero(np.any([m.any(axis=0) for m in masks], axis=0)) if masks else []
    if not len(rows):
        return slice(0, 0), slice(0, 0)
    return (slice(max(0, rows[0] - pad), rows[-1] + pad + 1),
            slice(max(0, cols[0] - pad), cols[-1] + pad + 1))


def _disc_cells(fm, centre: np.ndarray, radius: float) -> np.ndarray:
    """Cells whose centre lies in the disc."""
    h, w = fm.navigable.shape
    xs = fm.origin[0] + (np.arange(w) + 0.5) * fm.resolution
    ys = fm.origin[1] + (np.arange(h) + 0.5) * fm.resolution
    return (xs[None, :] - centre[0]) ** 2 + (ys[:, None] - centre[1]) ** 2 <= radius ** 2


def apply_ops(graph: SceneGraph, params: dict, ops: list[Op],
              new_id: Callable[[], int] | None = None) -> World:
    """`graph` (edited in place) with the parsed `ops` applied in order. Raises on the first
    op that does not fit the graph; nothing is written here."""
    world = World(graph, params, new_id)
    for op in ops:
        world.apply(op)
    return world


def reembed(world: World) -> None:
    """New texts of relabelled or added objects in every space HeroDB can embed text into;
    client-supplied (`precomputed:`) spaces keep the vectors they have. Only those objects:
    an update's embedding sets may hold just the part's nodes, so a node missing from them
    is not a node without a vector."""
    from herodb.embed import load_embedder
    objects = {o.id: o for o in world.g.objects}
    todo = sorted(i for i in world.new_text if i in objects)
    for es in world.g.embeddings:
        if es.model_id.startswith("precomputed:") or not todo:
            continue
        texts = [" ".join(x for x in (objects[i].label, objects[i].caption) if x) for i in todo]
        vecs = np.asarray(load_embedder(es.model_id).embed_text(texts), np.float32)
        for i, v in zip(todo, vecs):
            where = np.flatnonzero(es.node_ids == i)
            if where.size:
                es.vectors[where[0]] = v
            else:
                es.node_ids = np.append(es.node_ids, i)
                es.vectors = np.vstack([es.vectors, v[None, :]])

