"""The part of a scene's current version that a batch of update ops can read or change, loaded
with targeted SQL instead of the whole graph (docs/store.md "Updates").

The part holds every building, floor and room (few rows; room membership needs the polygons),
the objects the ops name with their points, and, on each floor an op's footprint or disc lies
on, the floor map, the nav nodes within reach of that region (the join radius of an
interactive node placed there, plus its footprint) and every edge that touches a loaded nav
node or may cross the region; plus the interactive nodes of the named objects, the nav nodes
the ops name, the far ends of loaded edges and the `contains` edges into loaded nodes. Rows
outside the part cannot change: the ops read nothing else (`herodb.updates.World` looks only at
its graph), so diffing the part's rows before and after the ops gives the version's changes.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from herodb.model import SceneGraph
from herodb.schema import OPEN, TABLES
from herodb.scene import graph_from_tables
from herodb.updates import Op, blocked_regions, disc_floor, robot_and_join_radius

PART_TABLES = ("buildings", "floors", "rooms", "objects", "navnodes", "edges", "floor_maps",
               "points")


@dataclass
class Part:
    graph: SceneGraph                  # the loaded rows as plain data
    old: dict[str, pa.Table]           # per table: the loaded open rows, `_rid` = their rowid
    outside: dict[str, set[int]]       # ids that loaded rows refer to outside the part, by layer
    next_id: int                       # the version's next free node id


class _Loader:
    def __init__(self, cur, scene_id: int) -> None:
        self.cur, self.sid = cur, scene_id

    def rows(self, table: str, where: str, params: list) -> pa.Table:
        return self.cur.sql(
            f"SELECT rowid AS _rid, * EXCLUDE (scene_id, from_version, to_version) FROM "
            f"store.{table}_rows WHERE scene_id = ? AND to_version = ? AND ({where})",
            params=[self.sid, OPEN, *params]).to_arrow_table()

    def next_id(self) -> int:
        parts = ", ".join(
            f"(SELECT max({c}) FROM store.{t}_rows WHERE scene_id = $1 AND to_version = $2)"
            for t, c in (("buildings", "building_id"), ("floors", "floor_id"),
                         ("rooms", "room_id"), ("objects", "object_id"),
                         ("navnodes", "navnode_id"), ("frames", "frame_id")))
        row = self.cur.execute(f"SELECT coalesce(greatest({parts}), 0)",
                               [self.sid, OPEN]).fetchall()
        return int(row[0][0]) + 1


def load_part(cur, scene_id: int, params: dict, ops: list[Op]) -> Part:
    """The rows of the scene's open (= current) version that `ops` can read or change."""
    load = _Loader(cur, scene_id)
    named = sorted({op.args["object_id"] for op in ops if "object_id" in op.args})
    old: dict[str, pa.Table] = {
        "buildings": load.rows("buildings", "true", []),
        "floors": load.rows("floors", "true", []),
        "rooms": load.rows("rooms", "true", []),
        "objects": load.rows("objects", "list_contains(?, object_id)", [named]),
        "points": load.rows("points", "layer = 'object' AND list_contains(?, node_id)",
                            [named]),
    }
    regions = _regions(ops, old, params)
    old["floor_maps"] = load.rows("floor_maps", "list_contains(?, floor_id)",
                                  [sorted({f for f, _, _ in regions})])
    boxes = _padded(regions, old["floor_maps"], params)
    ids = {op.args[k] for op in ops for k in ("src", "dst") if k in op.args}
    if any(op.kind == "unblock_nav" and "centre" in op.args for op in ops):
        ids |= {n for r in blocked_regions(params) for e in r["edges"] for n in e[:2]}
    near = " OR ".join(["(floor_id = ? AND x BETWEEN ? AND ? AND y BETWEEN ? AND ?)"] *
                       len(boxes)) or "false"
    navnodes = load.rows(
        "navnodes", f"(kind = 'interactive' AND list_contains(?, object_id)) OR "
                    f"list_contains(?, navnode_id) OR {near}",
        [named, sorted(ids), *[v for f, lo, hi in boxes for v in (f, lo[0], hi[0], lo[1], hi[1])]])
    loaded = navnodes.column("navnode_id").to_pylist()
    old["edges"] = _edges(load, loaded, boxes, old)
    ends = sorted({n for c in ("src", "dst") for n in old["edges"].column(c).to_pylist()}
                  - set(loaded) - _node_ids(old))
    if ends:
        navnodes = pa.concat_tables([navnodes, load.rows("navnodes",
                                                         "list_contains(?, navnode_id)",
                                                         [ends])])
    old["navnodes"] = navnodes
    tables = {t: old[t].drop_columns(["_rid"]) if t in old else _empty(cur, t) for t in TABLES}
    graph = graph_from_tables(tables, source=None, params=params, stats={})
    return Part(graph, old, _outside(old, set(named)), load.next_id())


def _empty(cur, table: str) -> pa.Table:
    return cur.sql(f"SELECT * EXCLUDE (scene_id, from_version, to_version) FROM "
                   f"store.{table}_rows LIMIT 0").to_arrow_table()


def _node_ids(old: dict[str, pa.Table]) -> set[int]:
    out: set[int] = set()
    for t, c in (("buildings", "building_id"), ("floors", "floor_id"), ("rooms", "room_id"),
                 ("objects", "object_id")):
        out |= set(old[t].column(c).to_pylist())
    return out


def _edges(load: _Loader, navnodes: list[int], boxes: list, old: dict) -> pa.Table:
    """Contains edges into loaded nodes; other edges touching a loaded nav node or whose
    segment's bounding box meets a region."""
    crossing = " OR ".join(
        ["(a.floor_id = ? AND least(a.x, b.x) <= ? AND greatest(a.x, b.x) >= ? AND "
         "least(a.y, b.y) <= ? AND greatest(a.y, b.y) >= ?)"] * len(boxes)) or "false"
    args = [v for f, lo, hi in boxes for v in (f, hi[0], lo[0], hi[1], lo[1])]
    return load.cur.sql(
        "WITH n AS (SELECT navnode_id, floor_id, x, y FROM store.navnodes_rows WHERE "
        "scene_id = $sid AND to_version = $open) "
        "SELECT e.rowid AS _rid, e.* EXCLUDE (scene_id, from_version, to_version) "
        "FROM store.edges_rows e LEFT JOIN n a ON e.src = a.navnode_id "
        "LEFT JOIN n b ON e.dst = b.navnode_id "
        "WHERE e.scene_id = $sid AND e.to_version = $open AND CASE WHEN e.kind = 'contains' "
        "THEN list_contains($parents, e.dst) ELSE list_contains($nav, e.src) OR "
        f"list_contains($nav, e.dst) OR ({_numbered(crossing)}) END",
        params={"sid": load.sid, "open": OPEN, "nav": navnodes,
                "parents": sorted(_node_ids(old)), **{f"p{i}": v for i, v in enumerate(args)}}
    ).to_arrow_table()


def _numbered(sql: str) -> str:
    """`?` placeholders as `$p0, $p1, ...` (the query also uses named parameters)."""
    pieces = sql.split("?")
    return "".join(p + (f"$p{i}" if i < len(pieces) - 1 else "") for i, p in
                   enumerate(pieces))


def _regions(ops: list[Op], old: dict[str, pa.Table], params: dict
             ) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """(floor, x-y min, x-y max) of every footprint an op frees or takes and every disc it
    blocks or unblocks, following moves in op order."""
    objects = {int(r["object_id"]): (int(r["floor_id"]), np.asarray(r["bbox_min"], float),
                                     np.asarray(r["bbox_max"], float),
                                     np.asarray(r["centroid"], float))
               for r in old["objects"].to_pylist()}
    floors = old["floors"].to_pylist()
    rooms = {int(r["room_id"]): int(r["floor_id"]) for r in old["rooms"].to_pylist()}
    out = [(f, lo[:2], hi[:2]) for f, lo, hi, _ in objects.values()]
    for op in ops:
        a = op.args
        if op.kind == "move_object" and a["object_id"] in objects:
            f, lo, hi, centroid = objects[a["object_id"]]
            if "centroid" in a:       # as World.move_object: the bbox moves with the centroid
                shift = np.asarray(a["centroid"]) - centroid
                lo, hi, centroid = lo + shift, hi + shift, np.asarray(a["centroid"])
            else:
                lo, hi = np.asarray(a["bbox_min"]), np.asarray(a["bbox_max"])
                centroid = (lo + hi) / 2
            objects[a["object_id"]] = (f, lo, hi, centroid)
            out.append((f, lo[:2], hi[:2]))
        elif op.kind == "add_object":
            f = a.get("floor_id", rooms.get(a.get("room_id", -1)))
            if f is None:
                f = next((int(x["floor_id"]) for x in floors
                          if x["z_floor"] - 0.5 <= a["bbox_min"][2] < x["z_ceiling"]), None)
            if f is not None:
                out.append((f, np.asarray(a["bbox_min"][:2]), np.asarray(a["bbox_max"][:2])))
        elif "centre" in a:
            f = disc_floor(op, floors)
            if f is None:
                continue
            c, r = np.asarray(a["centre"][:2]), a["radius"]
            out.append((f, c - r, c + r))
            if op.kind == "unblock_nav":        # the blocks it may lift
                out += [(f, np.asarray(b["centre"]) - b["radius"],
                         np.asarray(b["centre"]) + b["radius"])
                        for b in blocked_regions(params) if b["floor_id"] == f]
    return out


def _padded(regions: list, floor_maps: pa.Table, params: dict) -> list:
    """Each region grown by what an interactive node there can join (the join radius plus
    its padded footprint) and the cells the robot radius dilates."""
    robot, join = robot_and_join_radius(params)
    res = dict(zip(floor_maps.column("floor_id").to_pylist(),
                   floor_maps.column("resolution").to_pylist()))
    out = []
    for f, lo, hi in regions:
        half = (hi - lo) / 2 + robot + 2 * res.get(f, 0.0)
        reach = join + float(np.hypot(*half)) + robot + 2 * res.get(f, 0.0)
        out.append((int(f), ((lo + hi) / 2 - reach).tolist(), ((lo + hi) / 2 + reach).tolist()))
    return out


def _outside(old: dict[str, pa.Table], named: set[int]) -> dict[str, set[int]]:
    """Objects that loaded nav nodes and edges refer to but the part does not hold. They exist
    in the version (it was valid) and stay: removing one needs it named by an op, so loaded."""
    refs = set(old["navnodes"].column("object_id").drop_null().to_pylist())
    refs |= set(old["edges"].column("via_object").drop_null().to_pylist())
    return {"object": refs - named}
