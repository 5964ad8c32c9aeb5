"""Validation of a client's scene graph and its conversion to Arrow tables.

Everything is checked before anything is written; the first problem raises a
`ValidationError` naming table, row and field."""
from __future__ import annotations

import dataclasses
import math
import unicodedata
from typing import Any, Callable, Collection, Iterable

import numpy as np
import pyarrow as pa

from herodb.errors import InvalidArgument, ValidationError
from herodb.model import (EDGE_KINDS, NAVNODE_KINDS, Building, EmbeddingSet, Edge, Floor,
                          FloorMap, FrameRecord, NavNode, Object, PointSet, Room, SceneGraph)

LAYER_CLASSES: dict[str, type] = {
    "buildings": Building, "floors": Floor, "rooms": Room, "objects": Object,
    "navnodes": NavNode, "edges": Edge, "frames": FrameRecord, "floor_maps": FloorMap,
    "points": PointSet,
}
ID_LAYER = {"buildings": "building", "floors": "floor", "rooms": "room", "objects": "object",
            "navnodes": "navnode"}


MAX_SCENE_NAME = 200


def check_scene_name(name: object, field: str = "name") -> str:
    """A scene name prints as itself: a non-empty string of at most 200 characters without
    control or format characters (NUL, newlines, bidi overrides, zero-width marks) and without
    leading or trailing whitespace."""
    if not isinstance(name, str) or not name.strip() or len(name) > MAX_SCENE_NAME:
        raise InvalidArgument(f"scene name must be a non-empty string of at most "
                              f"{MAX_SCENE_NAME} characters", field=field)
    for i, ch in enumerate(name):
        if unicodedata.category(ch)[0] in "CZ" and ch != " ":
            raise InvalidArgument(f"scene name has a control, format or separator character "
                                  f"U+{ord(ch):04X} at position {i}; use printable "
                                  "characters and plain spaces", field=field)
    if name != name.strip():
        raise InvalidArgument("scene name may not start or end with a space", field=field)
    return name


def as_rows(table: str, items: Any) -> list:
    """Accept a list of dataclasses, or an Arrow table / list of dicts of the same fields."""
    cls = LAYER_CLASSES[table]
    if isinstance(items, pa.Table):
        items = items.to_pylist()
    rows = []
    names = {f.name for f in dataclasses.fields(cls)}
    for i, item in enumerate(items):
        if isinstance(item, cls):
            rows.append(item)
            continue
        if not isinstance(item, dict):
            raise ValidationError(f"expected {cls.__name__} or a mapping, got {type(item).__name__}",
                                  table=table, row=i)
        unknown = set(item) - names
        if unknown:
            raise ValidationError(f"unknown field(s) {sorted(unknown)}; known: {sorted(names)}",
                                  table=table, row=i)
        try:
            rows.append(cls(**item))
        except TypeError as exc:
            raise ValidationError(str(exc), table=table, row=i) from None
    return rows


class _Checker:
    def __init__(self, table: str) -> None:
        self.table = table

    def fail(self, row: int, field: str, message: str) -> None:
        raise ValidationError(message, table=self.table, row=row, field=field)

    def finite(self, row: int, field: str, value: Any, size: int | None = None) -> list[float]:
        try:
            arr = np.asarray(value, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            self.fail(row, field, f"not numeric: {value!r}")
        if size is not None and arr.size != size:
            self.fail(row, field, f"expected {size} numbers, got {arr.size}")
        if not np.all(np.isfinite(arr)):
            self.fail(row, field, f"NaN or infinite value in {arr.tolist()}")
        return arr.tolist()

    def scalar(self, row: int, field: str, value: Any, *, optional: bool = False,
               positive: bool = False) -> float | None:
        if value is None:
            if optional:
                return None
            self.fail(row, field, "missing")
        try:
            v = float(value)
        except (TypeError, ValueError):
            self.fail(row, field, f"not a number: {value!r}")
        if not math.isfinite(v):
            self.fail(row, field, f"NaN or infinite: {v}")
        if positive and v <= 0:
            self.fail(row, field, f"must be > 0, got {v}")
        return v

    def ref(self, row: int, field: str, value: Any, known: set[int], what: str,
            optional: bool = False) -> int | None:
        if value is None:
            if optional:
                return None
            self.fail(row, field, "missing")
        if int(value) not in known:
            self.fail(row, field, f"refers to {what} {value}, which is not in the graph")
        return int(value)


def _polygon_area_centroid(poly: np.ndarray) -> tuple[float, np.ndarray]:
    x, y = poly[:, 0], poly[:, 1]
    xs, ys = np.roll(x, -1), np.roll(y, -1)
    cross = x * ys - xs * y
    a = cross.sum() / 2.0
    if abs(a) < 1e-12:
        return 0.0, poly.mean(axis=0)
    c = np.array([((x + xs) * cross).sum(), ((y + ys) * cross).sum()]) / (6.0 * a)
    return abs(a), c


def validate(graph: SceneGraph, outside: dict[str, set[int]] | None = None,
             only: Collection[str] | None = None) -> dict[str, pa.Table]:
    """Check the whole graph; return one Arrow table per store table. `outside`: ids per layer
    that exist beyond `graph` (when it is a part of a version), so references to them pass.
    `only`: check and return just these tables (an update's part: the others hold rows of
    the committed version it edits, which no op changed)."""
    layers = {name: as_rows(name, getattr(graph, name)) for name in LAYER_CLASSES}
    ids: dict[str, set[int]] = {}
    seen: dict[int, tuple[str, int]] = {}
    for table, layer in ID_LAYER.items():
        ids[layer] = set()
        for i, item in enumerate(layers[table]):
            nid = int(item.id)
            if nid in seen:
                other = seen[nid]
                raise ValidationError(f"duplicate node id {nid} (also {other[0]} row {other[1]})",
                                      table=table, row=i, field="id")
            seen[nid] = (table, i)
            ids[layer].add(nid)
    for layer, extra in (outside or {}).items():
        ids[layer] |= extra
    checks: dict[str, Callable[[], pa.Table]] = {
        "buildings": lambda: _buildings(layers["buildings"]),
        "floors": lambda: _floors(layers["floors"], ids),
        "rooms": lambda: _rooms(layers["rooms"], ids, layers["floors"]),
        "objects": lambda: _objects(layers["objects"], ids),
        "navnodes": lambda: _navnodes(layers["navnodes"], ids),
        "edges": lambda: _edges(layers["edges"], ids, layers),
        "frames": lambda: _frames(layers["frames"], ids),
        "floor_maps": lambda: _floor_maps(layers["floor_maps"], ids),
        "points": lambda: _points(layers["points"], ids),
    }
    return {t: check() for t, check in checks.items() if only is None or t in only}


def _buildings(rows: list[Building]) -> pa.Table:
    return pa.table({"building_id": pa.array([int(b.id) for b in rows], pa.int64()),
                     "name": pa.array([b.name or "" for b in rows], pa.string())})


def _floors(rows: list[Floor], ids: dict[str, set[int]]) -> pa.Table:
    c = _Checker("floors")
    for i, f in enumerate(rows):
        c.ref(i, "building_id", f.building_id, ids["building"], "building")
        zf, zc = c.scalar(i, "z_floor", f.z_floor), c.scalar(i, "z_ceiling", f.z_ceiling)
        if zc <= zf:
            c.fail(i, "z_ceiling", f"z_ceiling {zc} must be above z_floor {zf}")
    return pa.table({
        "floor_id": pa.array([f.id for f in rows], pa.int64()),
        "building_id": pa.array([f.building_id for f in rows], pa.int64()),
        "level": pa.array([int(f.level) for f in rows], pa.int32()),
        "z_floor": pa.array([float(f.z_floor) for f in rows], pa.float64()),
        "z_ceiling": pa.array([float(f.z_ceiling) for f in rows], pa.float64()),
        "name": pa.array([f.name or "" for f in rows], pa.string())})


def _rooms(rows: list[Room], ids: dict[str, set[int]], floors: list[Floor]) -> pa.Table:
    c = _Checker("rooms")
    z_of_floor = {int(f.id): float(f.z_floor) for f in floors}
    polys, areas, centroids = [], [], []
    for i, r in enumerate(rows):
        c.ref(i, "floor_id", r.floor_id, ids["floor"], "floor")
        flat = c.finite(i, "polygon", r.polygon)
        if len(flat) < 6 or len(flat) % 2:
            c.fail(i, "polygon", "needs at least 3 [x, y] vertices")
        poly = np.asarray(flat).reshape(-1, 2)
        area, c2 = _polygon_area_centroid(poly)
        if r.area is not None:
            area = c.scalar(i, "area", r.area)
        cen = (c.finite(i, "centroid", r.centroid, 3) if r.centroid is not None
               else [float(c2[0]), float(c2[1]), z_of_floor[int(r.floor_id)]])
        c.scalar(i, "z_min", r.z_min, optional=True)
        c.scalar(i, "z_max", r.z_max, optional=True)
        polys.append(poly.tolist())
        areas.append(float(area))
        centroids.append(cen)
    return pa.table({
        "room_id": pa.array([r.id for r in rows], pa.int64()),
        "floor_id": pa.array([r.floor_id for r in rows], pa.int64()),
        "label": pa.array([r.label for r in rows], pa.string()),
        "caption": pa.array([r.caption for r in rows], pa.string()),
        "polygon": pa.array(polys, pa.list_(pa.list_(pa.float64()))),
        "area": pa.array(areas, pa.float64()),
        "centroid": pa.array(centroids, pa.list_(pa.float64())),
        "z_min": pa.array([r.z_min for r in rows], pa.float64()),
        "z_max": pa.array([r.z_max for r in rows], pa.float64())})


def _objects(rows: list[Object], ids: dict[str, set[int]]) -> pa.Table:
    c = _Checker("objects")
    cols: dict[str, list] = {k: [] for k in ("centroid", "bbox_min", "bbox_max", "color")}
    for i, o in enumerate(rows):
        c.ref(i, "room_id", o.room_id, ids["room"], "room", optional=True)
        c.ref(i, "floor_id", o.floor_id, ids["floor"], "floor")
        cols["centroid"].append(c.finite(i, "centroid", o.centroid, 3))
        lo, hi = c.finite(i, "bbox_min", o.bbox_min, 3), c.finite(i, "bbox_max", o.bbox_max, 3)
        if any(a > b for a, b in zip(lo, hi)):
            c.fail(i, "bbox_max", f"bbox_max {hi} is below bbox_min {lo}")
        cols["bbox_min"].append(lo)
        cols["bbox_max"].append(hi)
        cols["color"].append(None if o.color is None else c.finite(i, "color", o.color, 3))
        c.scalar(i, "movability_score", o.movability_score, optional=True)
        if o.interaction_cost is not None and c.scalar(i, "interaction_cost",
                                                       o.interaction_cost) < 0:
            c.fail(i, "interaction_cost", "must be >= 0")
        if int(o.n_points) < 0:
            c.fail(i, "n_points", "must be >= 0")
    return pa.table({
        "object_id": pa.array([o.id for o in rows], pa.int64()),
        "room_id": pa.array([o.room_id for o in rows], pa.int64()),
        "floor_id": pa.array([o.floor_id for o in rows], pa.int64()),
        "label": pa.array([o.label for o in rows], pa.string()),
        "caption": pa.array([o.caption for o in rows], pa.string()),
        "centroid": pa.array(cols["centroid"], pa.list_(pa.float64())),
        "bbox_min": pa.array(cols["bbox_min"], pa.list_(pa.float64())),
        "bbox_max": pa.array(cols["bbox_max"], pa.list_(pa.float64())),
        "n_points": pa.array([int(o.n_points) for o in rows], pa.int64()),
        "color": pa.array(cols["color"], pa.list_(pa.float64())),
        "movable": pa.array([bool(o.movable) for o in rows], pa.bool_()),
        "movability_score": pa.array([o.movability_score for o in rows], pa.float64()),
        "movability_source": pa.array([o.movability_source for o in rows], pa.string()),
        "interaction_cost": pa.array([o.interaction_cost for o in rows], pa.float64())})


def _navnodes(rows: list[NavNode], ids: dict[str, set[int]]) -> pa.Table:
    c = _Checker("navnodes")
    for i, n in enumerate(rows):
        c.ref(i, "floor_id", n.floor_id, ids["floor"], "floor")
        c.ref(i, "room_id", n.room_id, ids["room"], "room", optional=True)
        c.finite(i, "x/y/z", [n.x, n.y, n.z], 3)
        if n.kind not in NAVNODE_KINDS:
            c.fail(i, "kind", f"must be one of {NAVNODE_KINDS}, got {n.kind!r}")
        if n.kind == "interactive":
            c.ref(i, "object_id", n.object_id, ids["object"], "object")
        else:
            c.ref(i, "object_id", n.object_id, ids["object"], "object", optional=True)
        c.scalar(i, "clearance", n.clearance, optional=True)
    return pa.table({
        "navnode_id": pa.array([n.id for n in rows], pa.int64()),
        "floor_id": pa.array([n.floor_id for n in rows], pa.int64()),
        "room_id": pa.array([n.room_id for n in rows], pa.int64()),
        "x": pa.array([float(n.x) for n in rows], pa.float64()),
        "y": pa.array([float(n.y) for n in rows], pa.float64()),
        "z": pa.array([float(n.z) for n in rows], pa.float64()),
        "kind": pa.array([n.kind for n in rows], pa.string()),
        "object_id": pa.array([n.object_id for n in rows], pa.int64()),
        "clearance": pa.array([n.clearance for n in rows], pa.float64()),
        "name": pa.array([None if n.name is None else str(n.name) for n in rows], pa.string())})


def _hierarchy_edges(layers: dict[str, list]) -> list[tuple[int, int]]:
    """`contains` edges follow from the parent references; they are derived, never given."""
    pairs = [(f.building_id, f.id) for f in layers["floors"]]
    pairs += [(r.floor_id, r.id) for r in layers["rooms"]]
    pairs += [(o.room_id if o.room_id is not None else o.floor_id, o.id)
              for o in layers["objects"]]
    return [(int(a), int(b)) for a, b in pairs]


def _edges(rows: list[Edge], ids: dict[str, set[int]], layers: dict[str, list]) -> pa.Table:
    c = _Checker("edges")
    nav, objects = ids["navnode"], ids["object"]
    obstacle_of = {int(n.id): int(n.object_id) for n in layers["navnodes"]
                   if n.kind == "interactive" and n.object_id is not None}
    every = set().union(*ids.values())
    src, dst, kind, length, cost, via = [], [], [], [], [], []
    for i, e in enumerate(rows):
        if e.kind not in EDGE_KINDS or e.kind == "contains":
            c.fail(i, "kind", f"must be one of {[k for k in EDGE_KINDS if k != 'contains']} "
                              "(contains edges are derived from parent ids)")
        c.ref(i, "src", e.src, every, "node")
        c.ref(i, "dst", e.dst, every, "node")
        if e.kind in ("nav", "stairs"):
            c.ref(i, "src", e.src, nav, "nav node")
            c.ref(i, "dst", e.dst, nav, "nav node")
        elif e.kind == "interacts":  # a nav edge whose passage moves `via_object`
            c.ref(i, "src", e.src, nav, "nav node")
            c.ref(i, "dst", e.dst, nav, "nav node")
            moved = {obstacle_of[n] for n in (int(e.src), int(e.dst)) if n in obstacle_of}
            if not moved:
                c.fail(i, "kind", "an interacts edge must touch an interactive nav node")
            if e.via_object is None and len(moved) == 1:
                e = dataclasses.replace(e, via_object=moved.pop())
            elif e.via_object is not None and int(e.via_object) not in moved:
                c.fail(i, "via_object", f"{e.via_object} is not the obstacle of either end "
                                        f"({sorted(moved)})")
        elif e.kind == "adjacent":         # two rooms, or two objects, next to each other
            layer = "object" if int(e.src) in objects else "room"
            c.ref(i, "src", e.src, ids[layer], "room or object")
            c.ref(i, "dst", e.dst, ids[layer], layer)
        if e.length is not None and c.scalar(i, "length", e.length) < 0:
            c.fail(i, "length", "must be >= 0")
        if e.cost is not None and c.scalar(i, "cost", e.cost) < 0:
            c.fail(i, "cost", "must be >= 0")
        c.ref(i, "via_object", e.via_object, objects, "object", optional=True)
        src.append(int(e.src)); dst.append(int(e.dst)); kind.append(e.kind)
        length.append(e.length); cost.append(e.cost); via.append(e.via_object)
    for a, b in _hierarchy_edges(layers):
        src.append(a); dst.append(b); kind.append("contains")
        length.append(None); cost.append(None); via.append(None)
    return pa.table({"src": pa.array(src, pa.int64()), "dst": pa.array(dst, pa.int64()),
                     "kind": pa.array(kind, pa.string()),
                     "length": pa.array(length, pa.float64()),
                     "cost": pa.array(cost, pa.float64()),
                     "via_object": pa.array(via, pa.int64())})


def _frames(rows: list[FrameRecord], ids: dict[str, set[int]]) -> pa.Table:
    c = _Checker("frames")
    seen: set[int] = set()
    poses, ks = [], []
    for i, f in enumerate(rows):
        if int(f.id) in seen:
            c.fail(i, "id", f"duplicate frame id {f.id}")
        seen.add(int(f.id))
        pose = np.asarray(c.finite(i, "pose", f.pose, 16)).reshape(4, 4)
        rot = pose[:3, :3]
        if (not np.allclose(rot @ rot.T, np.eye(3), atol=1e-3) or np.linalg.det(rot) < 0
                or not np.allclose(pose[3], [0, 0, 0, 1], atol=1e-6)):
            c.fail(i, "pose", "not a rigid transform (rotation must be orthonormal with det +1, "
                              "last row 0 0 0 1)")
        k = np.asarray(c.finite(i, "intrinsics", f.intrinsics, 9)).reshape(3, 3)
        if k[0, 0] <= 0 or k[1, 1] <= 0 or not np.allclose(k[2], [0, 0, 1]):
            c.fail(i, "intrinsics", "needs fx, fy > 0 and last row 0 0 1")
        if int(f.width) <= 0 or int(f.height) <= 0:
            c.fail(i, "width/height", "must be positive")
        c.ref(i, "room_id", f.room_id, ids["room"], "room", optional=True)
        c.scalar(i, "timestamp", f.timestamp, optional=True)
        c.scalar(i, "visibility_weight", f.visibility_weight, optional=True)
        poses.append(pose.reshape(-1).tolist())
        ks.append(k.reshape(-1).tolist())
    return pa.table({
        "frame_id": pa.array([f.id for f in rows], pa.int64()),
        "timestamp": pa.array([f.timestamp for f in rows], pa.float64()),
        "pose": pa.array(poses, pa.list_(pa.float64())),
        "intrinsics": pa.array(ks, pa.list_(pa.float64())),
        "width": pa.array([int(f.width) for f in rows], pa.int32()),
        "height": pa.array([int(f.height) for f in rows], pa.int32()),
        "room_id": pa.array([f.room_id for f in rows], pa.int64()),
        "visibility_weight": pa.array([f.visibility_weight for f in rows], pa.float64())})


def _floor_maps(rows: list[FloorMap], ids: dict[str, set[int]]) -> pa.Table:
    c = _Checker("floor_maps")
    seen: set[int] = set()
    occ, nav, static, shapes = [], [], [], []
    for i, m in enumerate(rows):
        fid = c.ref(i, "floor_id", m.floor_id, ids["floor"], "floor")
        if fid in seen:
            c.fail(i, "floor_id", f"second map for floor {fid}")
        seen.add(fid)
        c.scalar(i, "resolution", m.resolution, positive=True)
        c.finite(i, "origin", m.origin, 2)
        o, n = np.asarray(m.occupancy), np.asarray(m.navigable)
        if o.ndim != 2 or o.size == 0:
            c.fail(i, "occupancy", f"must be a non-empty 2-D raster, got shape {o.shape}")
        if n.shape != o.shape:
            c.fail(i, "navigable", f"shape {n.shape} differs from occupancy {o.shape}")
        s = None if m.static is None else np.asarray(m.static)
        if s is not None and s.shape != o.shape:
            c.fail(i, "static", f"shape {s.shape} differs from occupancy {o.shape}")
        occ.append(np.ascontiguousarray(o, dtype=np.uint8).tobytes())
        nav.append(np.ascontiguousarray(n, dtype=bool).astype(np.uint8).tobytes())
        static.append(None if s is None else s.astype(bool).astype(np.uint8).tobytes())
        shapes.append(o.shape)
    return pa.table({
        "floor_id": pa.array([m.floor_id for m in rows], pa.int64()),
        "resolution": pa.array([float(m.resolution) for m in rows], pa.float64()),
        "origin_x": pa.array([float(m.origin[0]) for m in rows], pa.float64()),
        "origin_y": pa.array([float(m.origin[1]) for m in rows], pa.float64()),
        "height": pa.array([s[0] for s in shapes], pa.int32()),
        "width": pa.array([s[1] for s in shapes], pa.int32()),
        "occupancy": pa.array(occ, pa.binary()),
        "navigable": pa.array(nav, pa.binary()),
        "static": pa.array(static, pa.binary())})


def _points(rows: list[PointSet], ids: dict[str, set[int]]) -> pa.Table:
    c = _Checker("points")
    layer_of = {i: layer for layer in ("object", "room", "floor") for i in ids[layer]}
    seen: set[int] = set()
    layers, counts, xyzs, rgbs = [], [], [], []
    for i, p in enumerate(rows):
        nid = int(p.node_id)
        if nid not in layer_of:
            c.fail(i, "node_id", f"{nid} is not an object, room or floor of the graph")
        if nid in seen:
            c.fail(i, "node_id", f"second point set for node {nid}")
        seen.add(nid)
        xyz, rgb = np.asarray(p.xyz), np.asarray(p.rgb)
        if xyz.ndim != 2 or xyz.shape[1] != 3 or xyz.shape[0] == 0:
            c.fail(i, "xyz", f"must be a non-empty N x 3 array, got shape {xyz.shape}")
        if rgb.shape != xyz.shape:
            c.fail(i, "rgb", f"shape {rgb.shape} differs from xyz {xyz.shape}")
        if not np.issubdtype(xyz.dtype, np.number) or not np.isfinite(xyz).all():
            c.fail(i, "xyz", "NaN, infinite or non-numeric coordinate")
        if not np.issubdtype(rgb.dtype, np.integer) or rgb.min() < 0 or rgb.max() > 255:
            c.fail(i, "rgb", "must be integers in 0..255")
        layers.append(layer_of[nid])
        counts.append(int(xyz.shape[0]))
        xyzs.append(np.ascontiguousarray(xyz, dtype="<f4").tobytes())
        rgbs.append(np.ascontiguousarray(rgb, dtype=np.uint8).tobytes())
    return pa.table({
        "node_id": pa.array([int(p.node_id) for p in rows], pa.int64()),
        "layer": pa.array(layers, pa.string()),
        "n_points": pa.array(counts, pa.int64()),
        "xyz": pa.array(xyzs, pa.binary()),
        "rgb": pa.array(rgbs, pa.binary())})


def node_layers(tables: dict[str, pa.Table]) -> dict[int, tuple[str, int | None, int | None]]:
    """node id -> (layer, floor_id, room_id), for vector rows (of the node tables given)."""
    out: dict[int, tuple[str, int | None, int | None]] = {}
    spec = {"buildings": ("building", "building_id", None, None),
            "floors": ("floor", "floor_id", "floor_id", None),
            "rooms": ("room", "room_id", "floor_id", "room_id"),
            "objects": ("object", "object_id", "floor_id", "room_id"),
            "navnodes": ("navnode", "navnode_id", "floor_id", "room_id")}
    for table, (layer, idc, flc, rmc) in spec.items():
        if table not in tables:
            continue
        t = tables[table]
        idv = t.column(idc).to_pylist()
        flv = t.column(flc).to_pylist() if flc else [None] * len(idv)
        rmv = t.column(rmc).to_pylist() if rmc else [None] * len(idv)
        for i, f, r in zip(idv, flv, rmv):
            out[i] = (layer, f, r)
    return out


def validate_embeddings(sets: Iterable[EmbeddingSet], nodes: dict[int, Any]
                        ) -> list[tuple[EmbeddingSet, np.ndarray]]:
    """Check each embedding set; return it with its unit-normalised float32 vectors."""
    out = []
    seen_models: set[str] = set()
    for s_i, s in enumerate(sets):
        table = f"embeddings[{s_i}] ({s.model_id})"
        if not s.model_id:
            raise ValidationError("model_id is empty", table=table, field="model_id")
        if s.model_id in seen_models:
            raise ValidationError("two embedding sets with the same model_id", table=table,
                                  field="model_id")
        seen_models.add(s.model_id)
        vec = np.asarray(s.vectors, dtype=np.float32)
        node_ids = np.asarray(s.node_ids, dtype=np.int64).reshape(-1)
        if vec.ndim != 2 or vec.shape[0] != node_ids.size:
            raise ValidationError(f"vectors shape {vec.shape} does not match {node_ids.size} "
                                  "node ids", table=table, field="vectors")
        if len(set(node_ids.tolist())) != node_ids.size:
            raise ValidationError("duplicate node id", table=table, field="node_ids")
        for row, nid in enumerate(node_ids.tolist()):
            if nid not in nodes:
                raise ValidationError(f"node {nid} is not in the graph", table=table, row=row,
                                      field="node_ids")
        bad = ~np.isfinite(vec).all(axis=1)
        if bad.any():
            raise ValidationError("NaN or infinite component", table=table,
                                  row=int(np.argmax(bad)), field="vectors")
        norms = np.linalg.norm(vec, axis=1)
        if (norms < 1e-12).any():
            raise ValidationError("zero vector", table=table, row=int(np.argmin(norms)),
                                  field="vectors")
        # rows already unit (to float32 precision) are kept bit for bit: round trips are exact
        scale = np.where(np.abs(norms - 1.0) > 1e-5, norms, 1.0).astype(np.float32)
        out.append((s, vec / scale[:, None]))
    return out
