"""The part of a scene's current version that a batch of update ops can read or change, loaded
with targeted SQL instead of the whole graph (docs/store.md "Updates").

The part always holds the version's structure (buildings, floors, rooms: few rows, never
changed by an op; room membership needs the polygons) and the objects the ops name. What
else it holds follows from the ops (`_Needs`): the floor map of each floor where an op frees
or takes a footprint or blocks a disc; the interactive nodes of the named objects; the nav
nodes within reach of a place where an interactive node may be (re)joined (the join radius
plus its padded footprint); the edges that touch a loaded nav node, and the nav edges whose
segment may cross a footprint an op takes or a disc it blocks; the far ends of loaded edges;
the `contains` and `adjacent` edges of loaded objects; the points of moved or removed objects.
Rows outside the part cannot change: `herodb.updates.World` looks only at its graph, so diffing
the part's rows before and after the ops gives the version's changes.

The part is selected in memory from `OpenRows`, the writer's copy of the open rows of the
tables it selects from (objects, nav nodes, edges, floor maps), so an update reads nothing from
DuckDB but the points of moved or removed objects (large blobs, not kept: only which objects
have any, so a move of an object without stored points reads nothing).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from herodb.model import Building, Floor, Room, SceneGraph
from herodb.schema import OPEN, TABLES
from herodb.scene import graph_from_tables
from herodb.store import take_rows
from herodb.updates import Op, blocked_regions, disc_floor, robot_and_join_radius

Box = tuple[int, np.ndarray, np.ndarray]           # floor, x-y min, x-y max


@dataclass
class Structure:
    """Buildings, floors and rooms of a version (what every update reads, none changes)."""
    buildings: list[Building]
    floors: list[Floor]
    rooms: list[Room]


# the tables `OpenRows` keeps, and the columns that name an open row of each changeable table
# (edges may repeat: `Database` closes every open row of a key and re-adds the ones kept)
MIRRORED = ("objects", "navnodes", "edges", "floor_maps")
ROW_KEYS = {"objects": ("object_id",), "navnodes": ("navnode_id",), "floor_maps": ("floor_id",),
            "points": ("layer", "node_id"), "edges": ("src", "dst", "kind")}


class OpenRows:
    """The open rows of one scene's `MIRRORED` tables (its current version's, since the writer
    only keeps them while current == last), read once and then patched with what each update
    commits. Valid only for `generation`, the scene's commit count
    (`Database.scene_commits`): the store's writer (the directory's only one) drops it at any
    commit to the scene that did not patch it. Patches append chunks and mark dropped rows dead
    (`live`); once chunks pile up the appended ones are joined (`_sweep`)."""

    def __init__(self, cur, scene_id: int, generation: int) -> None:
        self.generation = generation
        self.tables = {t: cur.sql(
            f"SELECT * EXCLUDE (scene_id, from_version, to_version) FROM store.{t}_rows "
            "WHERE scene_id = ? AND to_version = ?", params=[scene_id, OPEN]).to_arrow_table()
            for t in MIRRORED}
        self.live = {t: np.ones(rows.num_rows, bool) for t, rows in self.tables.items()}
        self.point_objects = {int(n) for (n,) in cur.execute(
            "SELECT DISTINCT node_id FROM store.points_rows WHERE scene_id = ? AND "
            "to_version = ? AND layer = 'object'", [scene_id, OPEN]).fetchall()}

    def patch_points(self, gone: pa.Table, fresh: pa.Table) -> None:
        """Follow an update's object points: the rows it loaded (`gone`) replaced by the ones
        it wrote (`fresh`)."""
        self.point_objects -= set(gone.column("node_id").to_pylist())
        self.point_objects |= set(fresh.filter(pc.equal(fresh.column("layer"), "object"))
                                  .column("node_id").to_pylist())

    def has_vectors(self, model_id: str) -> bool:
        return vector_key(model_id) in self.tables

    def add_vectors(self, model_id: str, open_rows: pa.Table) -> None:
        """Keep the scene's open vector rows of one space from now on (the writer's read)."""
        self.live[vector_key(model_id)] = np.ones(open_rows.num_rows, bool)
        self.tables[vector_key(model_id)] = open_rows.drop_columns(["to_version"])

    def select_vectors(self, model_id: str, node_ids) -> pa.Table:
        key = vector_key(model_id)
        return self.select(key, _in(self.tables[key].column("node_id"), node_ids))

    def select(self, table: str, mask) -> pa.Table:
        """The live rows where `mask` holds, with `_rid`: their positions here."""
        rid = np.flatnonzero(np.asarray(mask, bool) & self.live[table])
        return take_rows(self.tables[table], rid.tolist()).add_column(
            0, "_rid", pa.array(rid, pa.int64()))

    def patch(self, table: str, gone: list[int], fresh: pa.Table) -> None:
        """Drop rows `gone` (`_rid`s), append `fresh` (an update's committed rows)."""
        t, live = self.tables[table], self.live[table]
        live[np.asarray(gone, np.int64)] = False
        if fresh.num_rows:
            fresh = fresh.select(t.column_names)
            if fresh.schema != t.schema:        # the cast costs more than the concat
                fresh = fresh.cast(t.schema)
            t = pa.concat_tables([t, fresh])
            live = np.concatenate([live, np.ones(fresh.num_rows, bool)])
        if t.column(0).num_chunks > _MAX_CHUNKS:
            t, live = _sweep(t, live)
        self.tables[table], self.live[table] = t, live


_MAX_CHUNKS = 32


def _sweep(t: pa.Table, live: np.ndarray) -> tuple[pa.Table, np.ndarray]:
    """Fold the chunks patches appended into one, keeping the first chunk (the rows as read)
    as it is; only once a quarter of the rows are dead, drop them, copying the whole table
    (for 5,000 objects' 512-d vectors, 10 MB: amortised over hundreds of updates instead of
    32)."""
    if np.count_nonzero(~live) * 4 >= len(live):
        return t.filter(pa.array(live)).combine_chunks(), np.ones(int(live.sum()), bool)
    first = len(t.column(0).chunk(0))
    return pa.concat_tables([t.slice(0, first), t.slice(first).combine_chunks()]), live


def vector_key(model_id: str) -> str:
    """The `OpenRows` table of one embedding space's open vector rows."""
    return f"vectors:{model_id}"


@dataclass
class Part:
    graph: SceneGraph                  # the loaded rows as plain data
    old: dict[str, pa.Table]           # per changeable table: its loaded open rows (`_rid`:
                                       # their place in `OpenRows`; absent for points)
    outside: dict[str, set[int]]       # ids that loaded rows refer to outside the part
    next_id: "NextId"


class NextId:
    """The version's next free node id, looked up on first use (most updates add no node)."""

    def __init__(self, cur, scene_id: int) -> None:
        self.cur, self.sid, self._value = cur, scene_id, None

    def take(self) -> int:
        if self._value is None:
            parts = ", ".join(
                f"(SELECT max({c}) FROM store.{t}_rows WHERE scene_id = $1 AND "
                "to_version = $2)"
                for t, c in (("buildings", "building_id"), ("floors", "floor_id"),
                             ("rooms", "room_id"), ("objects", "object_id"),
                             ("navnodes", "navnode_id"), ("frames", "frame_id")))
            row = self.cur.execute(f"SELECT coalesce(greatest({parts}), 0)",
                                   [self.sid, OPEN]).fetchall()
            self._value = int(row[0][0]) + 1
        value, self._value = self._value, self._value + 1
        return value


@dataclass
class _Needs:
    maps: set[int] = field(default_factory=set)          # floors whose map an op changes
    taken: list[Box] = field(default_factory=list)       # footprints taken, discs blocked
    joins: list[Box] = field(default_factory=list)       # where interactive nodes may join
    navnodes: set[int] = field(default_factory=set)      # nav nodes named by id
    points: set[int] = field(default_factory=set)        # objects whose points move or go
    nav: bool = False                                    # any op reads nav nodes or edges
    edges: bool = False          # any op can change edges even where no nav node is loaded


def load_structure(cur, scene_id: int, version: int) -> Structure:
    g = graph_from_tables({t: _version_rows(cur, t, scene_id, version) if t in (
        "buildings", "floors", "rooms") else _NO_ROWS for t in TABLES},
        source=None, params={}, stats={})
    return Structure(g.buildings, g.floors, g.rooms)


def load_part(cur, scene_id: int, rows: OpenRows, structure: Structure, params: dict,
              ops: list[Op]) -> Part:
    """The rows of the scene's open (= current) version that `ops` can read or change."""
    named = sorted({op.args["object_id"] for op in ops if "object_id" in op.args})
    old = {"objects": rows.select("objects", _is_in(rows, "objects", "object_id", named))}
    needs = _needs(ops, old["objects"], structure, params)
    if needs.points & rows.point_objects:
        old["points"] = cur.sql(
            "SELECT * EXCLUDE (scene_id, from_version, to_version) FROM store.points_rows "
            "WHERE scene_id = ? AND to_version = ? AND layer = 'object' AND "
            "list_contains(?, node_id)",
            params=[scene_id, OPEN, sorted(needs.points)]).to_arrow_table()
    if needs.maps:
        old["floor_maps"] = rows.select("floor_maps", _is_in(rows, "floor_maps", "floor_id",
                                                             needs.maps))
    if needs.nav:
        res = {} if "floor_maps" not in old else dict(zip(
            old["floor_maps"].column("floor_id").to_pylist(),
            old["floor_maps"].column("resolution").to_pylist()))
        _load_nav(rows, old, named, needs, _Pad(params, res))
    tables = {t: old[t].drop_columns(["_rid"]) if "_rid" in old[t].column_names else old[t]
              for t in old}
    tables = {t: tables.get(t, _NO_ROWS) for t in TABLES}
    graph = graph_from_tables(tables, source=None, params=params, stats={})
    graph.buildings, graph.floors, graph.rooms = (list(structure.buildings),
                                                  list(structure.floors), list(structure.rooms))
    return Part(graph, old, _outside(old, set(named)), NextId(cur, scene_id))


_NO_ROWS = pa.table({})


def changed_tables(part: Part, tables: dict[str, pa.Table]) -> dict[str, pa.Table]:
    """Of validated tables of the edited part, what is to be compared with `part.old`: the
    tables it loaded, `contains` edges only into its objects (the others are not loaded)."""
    out = {t: rows for t, rows in tables.items() if t in part.old}
    if "edges" in out:
        e = out["edges"]
        objects = pa.array(tables["objects"].column("object_id").to_pylist()
                           + part.old["objects"].column("object_id").to_pylist(), pa.int64())
        keep = pc.or_(pc.not_equal(e.column("kind"), "contains"),
                      pc.is_in(e.column("dst"), value_set=objects))
        out["edges"] = e.filter(keep)
    return out


def _is_in(rows: OpenRows, table: str, column: str, values) -> np.ndarray:
    return _in(rows.tables[table].column(column), values)


_FEW_IDS = 8        # up to this many ids, comparisons beat np.isin's set-up


def _in(column: pa.ChunkedArray, values) -> np.ndarray:
    """Mask: the column's value is one of `values` (null: no)."""
    if pa.types.is_integer(column.type):        # ids: numpy is ~20x faster than Arrow
        wanted = np.fromiter(values, np.int64)
        if not wanted.size:
            return np.zeros(len(column), bool)
        if column.null_count:                   # a null matches no id: fill it with a non-id
            column = column.fill_null(int(wanted.min()) - 1)
        ids = column.to_numpy()
        if wanted.size > _FEW_IDS:
            return np.isin(ids, wanted)
        mask = ids == wanted[0]                 # an update names one or a few ids: np.isin's
        for v in wanted[1:]:                    # set-up costs ~4x these comparisons
            mask |= ids == v
        return mask
    mask = pc.is_in(column, value_set=pa.array(sorted(values), column.type))
    return pc.fill_null(mask, False).to_numpy(zero_copy_only=False)


def _version_rows(cur, table: str, sid: int, version: int) -> pa.Table:
    return cur.sql(f"SELECT * EXCLUDE (scene_id, from_version, to_version) FROM "
                   f"store.{table}_rows WHERE scene_id = ? AND from_version <= ? AND "
                   "to_version > ?", params=[sid, version, version]).to_arrow_table()


class _Pad:
    """How far around a box the part must reach."""

    def __init__(self, params: dict, resolution: dict[int, float]) -> None:
        self.robot, self.join = robot_and_join_radius(params)
        self.res = resolution

    def cells(self, box: Box) -> Box:
        """The box grown by the cells the robot radius dilates (what a taken footprint can
        block)."""
        f, lo, hi = box
        pad = self.robot + 2 * self.res.get(f, 0.0)
        return f, lo - pad, hi + pad

    def reach(self, box: Box) -> Box:
        """The box's centre grown by the join radius plus an interactive node's padded
        footprint there (`join_candidate` looks no farther)."""
        f, lo, hi = box
        half = (hi - lo) / 2 + self.robot + 2 * self.res.get(f, 0.0)
        reach = self.join + float(np.hypot(*half))
        return f, (lo + hi) / 2 - reach, (lo + hi) / 2 + reach


def _load_nav(rows: OpenRows, old: dict, named: list[int], needs: _Needs, pad: _Pad) -> None:
    joins = [pad.reach(b) for b in needs.joins]
    taken = [pad.cells(b) for b in needs.taken]
    n = rows.tables["navnodes"]
    mask = ((_in(n.column("kind"), ["interactive"]) & _in(n.column("object_id"), named))
            | _is_in(rows, "navnodes", "navnode_id", needs.navnodes) | _in_boxes(n, joins))
    old["navnodes"] = rows.select("navnodes", mask)
    loaded = old["navnodes"].column("navnode_id").to_pylist()
    if not loaded and not needs.edges:    # e.g. set_movable(false) of a plain obstacle
        return
    old["edges"] = rows.select("edges", _edges(rows, loaded, named, taken))
    nav = old["edges"].filter(pc.not_equal(old["edges"].column("kind"), "contains"))
    ends = sorted({x for c in ("src", "dst") for x in nav.column(c).to_pylist()} - set(loaded))
    if ends:
        old["navnodes"] = pa.concat_tables([old["navnodes"], rows.select(
            "navnodes", _is_in(rows, "navnodes", "navnode_id", ends))])


def _in_boxes(navnodes: pa.Table, boxes: list[Box]) -> np.ndarray:
    """Mask: the nav node (x, y on its floor) lies in one of the boxes."""
    f, x, y = (navnodes.column(c).to_numpy() for c in ("floor_id", "x", "y"))
    mask = np.zeros(len(x), bool)
    for floor, lo, hi in boxes:
        mask |= (f == floor) & (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1])
    return mask


def _edges(rows: OpenRows, navnodes: list[int], objects: list[int], taken: list[Box]
           ) -> np.ndarray:
    """Mask: contains edges into the loaded objects; adjacency touching them; other edges
    touching a loaded nav node; nav edges between nav nodes whose segment's bounding box meets
    a taken box (on the floor of its source)."""
    e = rows.tables["edges"]
    kind, src, dst = e.column("kind"), e.column("src"), e.column("dst")
    contains, adjacent = _in(kind, ["contains"]), _in(kind, ["adjacent"])
    near_object = _in(src, objects) | _in(dst, objects)
    near_nav = _in(src, navnodes) | _in(dst, navnodes)
    mask = ((contains & _in(dst, objects)) | (adjacent & near_object)
            | (~contains & ~adjacent & near_nav))
    if not taken:
        return mask
    live = np.flatnonzero(rows.live["navnodes"])      # a changed node's old row is dead
    if not len(live):
        return mask
    n = rows.tables["navnodes"].take(pa.array(live, pa.int64()))
    ids = n.column("navnode_id").to_numpy()
    order = np.argsort(ids)
    s, d = src.to_numpy(), dst.to_numpy()
    a = order[np.minimum(np.searchsorted(ids, s, sorter=order), len(ids) - 1)]
    b = order[np.minimum(np.searchsorted(ids, d, sorter=order), len(ids) - 1)]
    both = (ids[a] == s) & (ids[b] == d)
    f, x, y = (n.column(c).to_numpy() for c in ("floor_id", "x", "y"))
    crossing = np.zeros(len(s), bool)
    for floor, lo, hi in taken:
        crossing |= ((f[a] == floor) & (np.minimum(x[a], x[b]) <= hi[0])
                     & (np.maximum(x[a], x[b]) >= lo[0]) & (np.minimum(y[a], y[b]) <= hi[1])
                     & (np.maximum(y[a], y[b]) >= lo[1]))
    return mask | (~contains & ~near_nav & both & crossing)


def _needs(ops: list[Op], objects: pa.Table, structure: Structure, params: dict) -> _Needs:
    """What the ops read, following moves in op order (as `World` applies them). An op that
    names an object not loaded after an `add_object` of the same batch may name the object
    that add makes (clients name it by the id it will get): it is followed at the place of
    every earlier add (a superset of what it can touch)."""
    boxes = {int(r["object_id"]): [(int(r["floor_id"]), np.asarray(r["bbox_min"], float),
                                    np.asarray(r["bbox_max"], float),
                                    np.asarray(r["centroid"], float))]
             for r in objects.to_pylist()}
    floors = [(f.id, f.z_floor, f.z_ceiling) for f in structure.floors]
    room_floor = {r.id: r.floor_id for r in structure.rooms}
    added: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
    n = _Needs()
    for op in ops:
        a = op.args
        oid = a.get("object_id")
        if oid is not None and oid not in boxes and added:
            boxes[oid] = list(added)
        places = boxes.get(oid, []) if oid is not None else []
        if op.kind != "set_label":
            n.nav = True
        if op.kind not in ("set_label", "set_movable") or a.get("movable"):
            n.edges = True        # a plain set_label / set_movable(false) changes no edge
        if op.kind == "move_object" and places:
            boxes[oid] = [_moved(place, a) for place in places]
            for f, lo, hi, _ in boxes[oid]:
                n.maps.add(f)
                n.taken.append((f, lo[:2], hi[:2]))
                n.joins.append((f, lo[:2], hi[:2]))
            n.points.add(oid)
        elif op.kind == "remove_object" and places:
            n.maps |= {f for f, *_ in places}
            n.points.add(oid)
        elif op.kind == "set_movable" and a["movable"]:
            for f, lo, hi, _ in places:
                n.maps.add(f)
                n.joins.append((f, lo[:2], hi[:2]))
        elif op.kind == "add_object":
            f = a.get("floor_id", room_floor.get(a.get("room_id", -1)))
            if f is None:
                f = next((i for i, lo_z, hi_z in floors
                          if lo_z - 0.5 <= a["bbox_min"][2] < hi_z), None)
            if f is not None:
                lo, hi = np.asarray(a["bbox_min"], float), np.asarray(a["bbox_max"], float)
                added.append((f, lo, hi, np.asarray(a.get("centroid", (lo + hi) / 2), float)))
                n.maps.add(f)
                n.taken.append((f, lo[:2], hi[:2]))
                n.joins.append((f, lo[:2], hi[:2]))
        elif "centre" in a:
            _disc_needs(n, op, floors, params)
        elif "src" in a:
            n.navnodes |= {a["src"], a["dst"]}
    return n


def _moved(place: tuple, a: dict) -> tuple:
    """An object's (floor, bbox min, bbox max, centroid) after `move_object` with args `a`
    (as World.move_object: the bbox moves with the centroid, or is given)."""
    f, lo, hi, centroid = place
    if "centroid" in a:
        shift = np.asarray(a["centroid"], float) - centroid
        return f, lo + shift, hi + shift, np.asarray(a["centroid"], float)
    lo, hi = np.asarray(a["bbox_min"], float), np.asarray(a["bbox_max"], float)
    return f, lo, hi, (lo + hi) / 2


def _disc_needs(n: _Needs, op: Op, floors: list, params: dict) -> None:
    f = disc_floor(op, floors)
    if f is None:
        return
    c, r = np.asarray(op.args["centre"][:2]), op.args["radius"]
    n.maps.add(f)
    if op.kind == "block_nav":
        n.taken.append((f, c - r, c + r))
    else:                            # the ends of the edges the blocks it may lift dropped
        n.navnodes |= {x for b in blocked_regions(params) if b["floor_id"] == f
                       for e in b["edges"] for x in e[:2]}


def _outside(old: dict[str, pa.Table], named: set[int]) -> dict[str, set[int]]:
    """Objects that loaded nav nodes and edges (adjacency's far ends too) refer to but the
    part does not hold, and the parents of loaded `contains` edges. They exist in the version (it was valid) and stay:
    removing an object needs it named by an op, so loaded."""
    refs: set[int] = set()
    if "navnodes" in old:
        refs |= set(old["navnodes"].column("object_id").drop_null().to_pylist())
    if "edges" in old:
        refs |= set(old["edges"].column("via_object").drop_null().to_pylist())
        adjacent = old["edges"].filter(pc.equal(old["edges"].column("kind"), "adjacent"))
        refs |= {n for c in ("src", "dst") for n in adjacent.column(c).to_pylist()}
    return {"object": refs - named}
