"""Spark-DSG (Hydra's dynamic scene graphs, the `spark_dsg` package) in and out.

Layer mapping: objects <-> OBJECTS (2), nav nodes <-> PLACES (3), rooms <-> ROOMS (4),
buildings <-> BUILDINGS (5); node symbols O/p/R/B carry the HeroDB id as their index. Spark-DSG
has no floor layer: floors travel in the building's metadata (`herodb_floors`, their floor maps
in `herodb_floor_maps`) and each node's metadata names its `floor_id`; a file without them gets
one floor per building spanning its nodes (and its mesh), a floor map derived from its places'
free radii and its mesh (`planner.free_space`) where they give one, and the mesh's vertices as
stored points (object, else room, else floor; voxel-downsampled). Parent links are interlayer edges (building-room, room-object, room-place, and
place-object for an interactive nav node's obstacle); place-place edges are nav edges (their
`kind`, `cost` in metadata: nav, stairs, interacts), room-room and object-object edges are
adjacency. Everything else HeroDB keeps (captions, movability, polygons, areas) rides in node
metadata. What an import cannot keep is counted in its stats (`dsg.skipped`): nodes of other
layers or partitions (agents, mesh places) and their edges, building-building edges, a second
parent of the same layer, and the place-object edges of free places (used to find the object's
room, not stored)."""
from __future__ import annotations

import base64
import dataclasses
import zlib
from collections import defaultdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from herodb import model as m
from herodb.errors import InvalidArgument, ValidationError

if TYPE_CHECKING:
    from herodb.scene import Scene

OBJECTS, PLACES, ROOMS, BUILDINGS = 2, 3, 4, 5
# a mesh's vertices in a floor map (the ingest's navigation defaults) and as stored points
FLOOR_BAND, OBSTACLE_MIN, OBSTACLE_MAX = 0.1, 0.1, 1.5     # metres from the floor
VOXEL = 0.05                                               # metres per stored point
SYMBOL = {OBJECTS: "O", PLACES: "p", ROOMS: "R", BUILDINGS: "B"}


# -- export ---------------------------------------------------------------------------------
def export_dsg(scene: "Scene", out: Path) -> Path:
    """Write the scene version as a Spark-DSG file (JSON for .json, else the binary format)."""
    import spark_dsg as dsg

    if out.exists():
        raise InvalidArgument("output already exists; choose a new path", path=str(out))
    g = scene.graph()
    G = dsg.DynamicSceneGraph()
    G.metadata.set({"herodb": {"scene": scene.name, "version": scene.version}})
    sym = _symbols(g)
    floors = {f.id: f for f in g.floors}
    building_of_floor = {f.id: f.building_id for f in g.floors}
    for b in g.buildings:
        a = dsg.SemanticNodeAttributes()
        a.name = b.name or ""
        mine = {f.id for f in g.floors if f.building_id == b.id}
        a.metadata.set({"herodb_floors": [dataclasses.asdict(f) for f in g.floors
                                          if f.id in mine],
                        "herodb_floor_maps": [_pack_map(fm) for fm in g.floor_maps
                                              if fm.floor_id in mine]})
        G.add_node(BUILDINGS, sym[b.id], a)
    labels = {ROOMS: _labelspace(r.label for r in g.rooms),
              OBJECTS: _labelspace(o.label for o in g.objects)}
    for layer, space in labels.items():
        G.set_labelspace(dsg.Labelspace({i: n for n, i in space.items()}), layer, 0)
    for r in g.rooms:
        a = dsg.RoomNodeAttributes()
        poly = np.asarray(r.polygon, np.float64)
        fl = floors[r.floor_id]
        lo = np.r_[poly.min(0), r.z_min if r.z_min is not None else fl.z_floor]
        hi = np.r_[poly.max(0), r.z_max if r.z_max is not None else fl.z_ceiling]
        _common(a, r.centroid, lo, hi, r.label, labels[ROOMS])
        a.metadata.set({"floor_id": r.floor_id, "label": r.label, "caption": r.caption,
                        "polygon": poly.tolist(), "area": r.area, "z_min": r.z_min,
                        "z_max": r.z_max})
        G.add_node(ROOMS, sym[r.id], a)
        G.insert_edge(sym[building_of_floor[r.floor_id]], sym[r.id])
    for o in g.objects:
        a = dsg.ObjectNodeAttributes()
        _common(a, o.centroid, o.bbox_min, o.bbox_max, o.label, labels[OBJECTS])
        if o.color is not None:
            a.color = np.clip(np.rint(np.asarray(o.color) * 255), 0, 255).astype(np.uint8)
        a.metadata.set({k: getattr(o, k) for k in (
            "floor_id", "label", "caption", "bbox_min", "bbox_max", "n_points", "color",
            "movable", "movability_score", "movability_source", "interaction_cost")})
        G.add_node(OBJECTS, sym[o.id], a)
        parent = o.room_id if o.room_id is not None else building_of_floor[o.floor_id]
        G.insert_edge(sym[parent], sym[o.id])
    for n in g.navnodes:
        a = dsg.PlaceNodeAttributes()
        a.position = np.array([n.x, n.y, n.z], np.float64)
        a.distance = float(n.clearance) if n.clearance is not None else 0.0
        a.name = n.name or ""
        a.metadata.set({"floor_id": n.floor_id, "kind": n.kind, "clearance": n.clearance,
                        "name": n.name})
        G.add_node(PLACES, sym[n.id], a)
        if n.room_id is not None:
            G.insert_edge(sym[n.room_id], sym[n.id])
        if n.object_id is not None:
            G.insert_edge(sym[n.id], sym[n.object_id])
    for e in g.edges:
        info = dsg.EdgeAttributes()
        if e.length is not None:
            info.weight, info.weighted = float(e.length), True
        info.metadata.set({"kind": e.kind, "cost": e.cost, "via_object": e.via_object})
        G.insert_edge(sym[e.src], sym[e.dst], info)
    tmp = out.with_name(out.name + ".partial" + out.suffix)
    G.save(str(tmp))
    tmp.replace(out)
    return out


def _symbols(g: m.SceneGraph) -> dict[int, Any]:
    import spark_dsg as dsg

    out = {}
    for layer, items in ((BUILDINGS, g.buildings), (ROOMS, g.rooms), (OBJECTS, g.objects),
                         (PLACES, g.navnodes)):
        for x in items:
            out[x.id] = dsg.NodeSymbol(SYMBOL[layer], int(x.id))
    return out


def _labelspace(labels) -> dict[str, int]:
    return {name: i for i, name in enumerate(sorted({x for x in labels if x}))}


def _common(a, position, lo, hi, label: str | None, space: dict[str, int]) -> None:
    import spark_dsg as dsg

    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    a.position = np.asarray(position, np.float64)
    a.bounding_box = dsg.BoundingBox((hi - lo).astype(np.float32),
                                     ((hi + lo) / 2).astype(np.float32))
    a.name = label or ""
    if label:
        a.semantic_label = space[label]


# -- import ---------------------------------------------------------------------------------
def read_dsg(path: Path) -> m.SceneGraph:
    """A SceneGraph from a Spark-DSG file (JSON or binary, as `spark_dsg` reads it)."""
    import spark_dsg as dsg

    if not path.is_file():
        raise InvalidArgument("Spark-DSG file not found", path=str(path))
    try:
        G = dsg.DynamicSceneGraph.load(str(path))
    except Exception as exc:  # noqa: BLE001 - the library raises bare RuntimeErrors
        raise ValidationError(f"not a Spark-DSG file spark_dsg can read: {exc}",
                              path=str(path)) from None
    return _Reader(G, path).graph()


class _Reader:
    def __init__(self, G, path: Path) -> None:
        self.G, self.path = G, path
        self.nodes = {layer: list(G.get_layer(layer).nodes) if G.has_layer(layer) else []
                      for layer in SYMBOL}
        self.layer_of = {n.id.value: layer for layer, ns in self.nodes.items() for n in ns}
        self.ids = self._ids()
        self.mesh = _mesh(G)
        self.skipped: dict[str, int] = defaultdict(int)
        self.parents: dict[int, list[int]] = defaultdict(list)   # child value -> parents
        self.links: dict[int, list[int]] = defaultdict(list)     # place -> objects
        self.same_layer: dict[int, list] = defaultdict(list)     # layer -> its edges
        for n in G.nodes:
            if n.id.value not in self.layer_of:
                self.skipped[f"layer {n.layer} nodes"] += 1
        for e in G.edges:
            a, b = e.source, e.target
            if a not in self.layer_of or b not in self.layer_of:
                self.skipped["edges to nodes not imported"] += 1
            elif self.layer_of[a] == self.layer_of[b]:
                self.same_layer[self.layer_of[a]].append(e)
            else:
                if self.layer_of[a] < self.layer_of[b]:
                    a, b = b, a                                    # a is the upper layer
                if (self.layer_of[a], self.layer_of[b]) == (PLACES, OBJECTS):
                    self.links[a].append(b)
                else:
                    self.parents[b].append(a)
        for ups in self.parents.values():
            layers = [self.layer_of[p] for p in ups]
            self.skipped["second parents"] += len(layers) - len(set(layers))

    def _ids(self) -> dict[int, int]:
        """HeroDB id per symbol value: the symbol's index when indices are unique, else a
        fresh numbering in layer order."""
        values = [n.id.value for layer in (BUILDINGS, ROOMS, OBJECTS, PLACES)
                  for n in self.nodes[layer]]
        index = [self.G.get_node(v).id.category_id for v in values]
        if len(set(index)) == len(index) and all(0 <= i < 1 << 62 for i in index):
            return dict(zip(values, index))
        return {v: i + 1 for i, v in enumerate(values)}

    def fail(self, node, message: str) -> None:
        raise ValidationError(f"node {node.id.str()}: {message}", path=str(self.path))

    def _label(self, node, layer: int) -> str | None:
        meta = node.attributes.metadata.get()
        if meta.get("label"):
            return str(meta["label"])
        space = self.G.get_labelspace(layer, 0)
        label = node.attributes.semantic_label
        name = space.get_category(label) if space is not None else None
        return name or node.attributes.name or None

    def _parent(self, value: int, layer: int) -> int | None:
        ups = [p for p in self.parents.get(value, []) if self.layer_of[p] == layer]
        return ups[0] if ups else None

    def graph(self) -> m.SceneGraph:
        g = m.SceneGraph(source="spark-dsg", params={"file": self.path.name})
        used = set(self.ids.values())
        floor_of_building: dict[int, list[m.Floor]] = {}
        buildings = [(self.ids[b.id.value], b.attributes.name or "",
                      b.attributes.metadata.get().get("herodb_floors") or [])
                     for b in self.nodes[BUILDINGS]]
        stored_maps = [fm for b in self.nodes[BUILDINGS]
                       for fm in b.attributes.metadata.get().get("herodb_floor_maps") or []]
        if not buildings:                      # a graph without a building gets one
            buildings = [(max(used, default=0) + 1, "", [])]
            used.add(buildings[0][0])
        for bid, name, stored in buildings:
            g.buildings.append(m.Building(bid, name))
            floors = [m.Floor(**{**f, "building_id": bid}) for f in stored]
            if not floors:
                fid = max(used) + 1
                used.add(fid)
                z_lo, z_hi = self._z_span()
                floors = [m.Floor(fid, bid, 0, z_lo, max(z_hi, z_lo + 2.0), "floor 0")]
            floor_of_building[bid] = floors
            g.floors += floors
        floor_ids = {f.id for f in g.floors}
        default_floor = g.floors[0].id

        def floor_of(node) -> int:
            fid = node.attributes.metadata.get().get("floor_id")
            if fid in floor_ids:
                return int(fid)
            b = self._parent(node.id.value, BUILDINGS)
            if b is None and self.layer_of[node.id.value] != ROOMS:
                r = self._parent(node.id.value, ROOMS)
                b = self._parent(r, BUILDINGS) if r is not None else None
            return floor_of_building[self.ids[b]][0].id if b is not None else default_floor

        for r in self.nodes[ROOMS]:
            meta = r.attributes.metadata.get()
            g.rooms.append(m.Room(
                self.ids[r.id.value], floor_of(r), self._polygon(r), label=self._label(r, ROOMS),
                caption=meta.get("caption"), centroid=_floats(r.attributes.position),
                area=meta.get("area"), z_min=meta.get("z_min"), z_max=meta.get("z_max")))
        for o in self.nodes[OBJECTS]:
            meta = o.attributes.metadata.get()
            box = o.attributes.bounding_box
            room = self._parent(o.id.value, ROOMS)
            if room is None:      # Hydra hangs objects under places; take the place's room
                place = next((p for p, objs in self.links.items() if o.id.value in objs), None)
                room = self._parent(place, ROOMS) if place is not None else None
            pos = _floats(o.attributes.position)
            lo, hi = (_floats(box.min), _floats(box.max)) if np.any(box.dimensions > 0) else (
                pos, pos)
            lo, hi = meta.get("bbox_min", lo), meta.get("bbox_max", hi)   # exact when ours
            g.objects.append(m.Object(
                self.ids[o.id.value], self.ids[room] if room is not None else None, floor_of(o),
                pos, lo, hi, label=self._label(o, OBJECTS), caption=meta.get("caption"),
                n_points=int(meta.get("n_points") or 0),
                color=meta["color"] if "color" in meta else (
                    np.asarray(o.attributes.color) / 255.0).tolist(),
                movable=bool(meta.get("movable", False)),
                movability_score=meta.get("movability_score"),
                movability_source=meta.get("movability_source"),
                interaction_cost=meta.get("interaction_cost")))
        interactive = set()
        for p in self.nodes[PLACES]:
            meta = p.attributes.metadata.get()
            kind = meta.get("kind") or "free"
            objs = self.links.get(p.id.value, [])
            if kind == "interactive" and len(objs) != 1:
                self.fail(p, f"an interactive place needs one object edge, it has {len(objs)}")
            if kind == "interactive":
                interactive.add(p.id.value)
            room = self._parent(p.id.value, ROOMS)
            xyz = _floats(p.attributes.position)
            g.navnodes.append(m.NavNode(
                self.ids[p.id.value], floor_of(p), *xyz, kind=kind,
                room_id=self.ids[room] if room is not None else None,
                object_id=self.ids[objs[0]] if kind == "interactive" else None,
                clearance=meta.get("clearance", p.attributes.distance),
                name=meta.get("name") or p.attributes.name or None))
        for layer, kind in ((PLACES, "nav"), (ROOMS, "adjacent"), (OBJECTS, "adjacent")):
            g.edges += [self._edge(e, kind, interactive) for e in self.same_layer[layer]]
        if self.same_layer[BUILDINGS]:           # HeroDB relates buildings only by parents
            self.skipped["B-B edges"] += len(self.same_layer[BUILDINGS])
        self.skipped["p-O edges of free places"] += sum(
            len(objs) for p, objs in self.links.items() if p not in interactive)
        g.floor_maps, how = self._floor_maps(g, stored_maps)
        g.points = self._points(g)
        g.stats = {"dsg": {"nodes": {SYMBOL[k]: len(v) for k, v in self.nodes.items()},
                           "skipped": {k: n for k, n in self.skipped.items() if n},
                           "floor_maps": how}}
        return g

    def _floor_maps(self, g: m.SceneGraph, stored: list[dict]
                    ) -> tuple[list[m.FloorMap], dict[str, str]]:
        """The floor maps a HeroDB export carried, else one per floor derived from its places'
        free radii (planner.free_space); how each floor got its map, or why it has none."""
        from planner.free_space import free_space_raster

        maps = {fm.floor_id: fm for fm in (_unpack_map(d, self.path) for d in stored)}
        how = {str(f): "stored in the file" for f in maps}
        for f in g.floors:
            if f.id in maps:
                continue
            places = [n for n in g.navnodes if n.floor_id == f.id and (n.clearance or 0) > 0]
            ground = walls = np.zeros((0, 2))
            if self.mesh is not None:
                h = self.mesh[0][:, 2] - f.z_floor
                ground = self.mesh[0][np.abs(h) <= FLOOR_BAND, :2]
                walls = self.mesh[0][(h > OBSTACLE_MIN) & (h < OBSTACLE_MAX), :2]
            if not places and not len(ground):
                how[str(f.id)] = ("none: no place on this floor has a free radius (distance) "
                                  "and no mesh vertex lies at its floor level")
                continue
            mine = {n.id for n in places}
            index = {n.id: i for i, n in enumerate(places)}
            edges = [(index[e.src], index[e.dst]) for e in g.edges if e.kind in (
                "nav", "interacts") and e.src in mine and e.dst in mine]
            boxes = [[*o.bbox_min[:2], *o.bbox_max[:2]] for o in g.objects if o.floor_id == f.id]
            space = free_space_raster(
                np.array([[n.x, n.y] for n in places]), np.array([n.clearance for n in places]),
                np.array(edges).reshape(-1, 2), np.array(boxes).reshape(-1, 4),
                floor_points=ground, obstacle_points=walls)
            maps[f.id] = m.FloorMap(f.id, space.resolution, space.origin, space.occupancy,
                                    space.navigable)
            how[str(f.id)] = f"derived from the free radii of {len(places)} places" + (
                f" and {len(ground) + len(walls)} mesh vertices" if len(ground) + len(walls)
                else "")
        return list(maps.values()), how

    def _points(self, g: m.SceneGraph) -> list[m.PointSet]:
        """The mesh's vertices as stored points: each in the object whose box holds it, else
        the room whose outline holds it (on its floor), else its floor; voxel-downsampled."""
        if self.mesh is None:
            return []
        import shapely

        from ingest.pointsets import point_sets

        xyz, rgb = self.mesh
        floors = sorted(g.floors, key=lambda f: f.z_floor)
        starts = np.array([f.z_floor for f in floors])
        on = np.clip(np.searchsorted(starts, xyz[:, 2] + FLOOR_BAND, "right") - 1, 0, None)
        owner = np.array([f.id for f in floors], np.int64)[on]
        for r in g.rooms:
            k = next(i for i, f in enumerate(floors) if f.id == r.floor_id)
            inside = shapely.intersects_xy(shapely.Polygon(r.polygon), xyz[:, 0], xyz[:, 1])
            owner[inside & (on == k)] = r.id
        for o in g.objects:
            lo, hi = np.asarray(o.bbox_min), np.asarray(o.bbox_max)
            owner[np.all((xyz >= lo) & (xyz <= hi), axis=1)] = o.id
        return point_sets(xyz, rgb, owner, VOXEL)

    def _edge(self, e, default: str, interactive: set[int]) -> m.Edge:
        meta = e.info.metadata.get()
        kind = meta.get("kind") or default
        if default == "nav" and kind == "nav" and {e.source, e.target} & interactive:
            kind = "interacts"
        length = float(e.info.weight) if e.info.weighted else None
        if length is None and default == "nav":
            a, b = (np.asarray(self.G.get_node(v).attributes.position) for v in (e.source,
                                                                                  e.target))
            length = float(np.linalg.norm(a - b))
        via = meta.get("via_object")
        return m.Edge(self.ids[e.source], self.ids[e.target], kind, length, meta.get("cost"),
                      int(via) if via is not None else None)

    def _polygon(self, r) -> list[list[float]]:
        """The stored outline, else the room's box, else the hull of its places."""
        meta = r.attributes.metadata.get()
        if meta.get("polygon"):
            return meta["polygon"]
        box = r.attributes.bounding_box
        if (box.dimensions[:2] > 0).all():
            (x0, y0), (x1, y1) = box.min[:2], box.max[:2]
            return [[float(x0), float(y0)], [float(x1), float(y0)], [float(x1), float(y1)],
                    [float(x0), float(y1)]]
        places = [np.asarray(self.G.get_node(v).attributes.position)[:2]
                  for v, ups in self.parents.items() if r.id.value in ups
                  and self.layer_of[v] == PLACES]
        if len(places) >= 3:
            from scipy.spatial import ConvexHull, QhullError
            try:
                hull = ConvexHull(np.asarray(places))
                return np.asarray(places)[hull.vertices].tolist()
            except QhullError:
                pass
        self.fail(r, "a room needs an outline: no polygon metadata, no 2-D bounding box and "
                     "fewer than 3 non-collinear places")
        return []

    def _z_span(self) -> tuple[float, float]:
        zs = [float(np.asarray(n.attributes.position)[2]) for layer in (ROOMS, OBJECTS, PLACES)
              for n in self.nodes[layer]]
        if self.mesh is not None:           # the floor the mesh shows, not the nodes above it
            zs += np.percentile(self.mesh[0][:, 2], [1, 99]).tolist()
        return (min(zs), max(zs)) if zs else (0.0, 2.5)


def _mesh(G) -> tuple[np.ndarray, np.ndarray] | None:
    """The mesh's vertices (N x 3) and colours (N x 3 uint8), or None without a mesh."""
    if not G.has_mesh() or G.mesh.num_vertices() == 0:
        return None
    v = np.asarray(G.mesh.get_vertices(), np.float64)
    xyz = np.ascontiguousarray(v[:3].T)
    rgb = np.clip(np.rint(v[3:6].T * 255), 0, 255).astype(np.uint8) if len(v) >= 6 else \
        np.full((len(xyz), 3), 180, np.uint8)
    keep = np.isfinite(xyz).all(1)
    return xyz[keep], rgb[keep]


def _pack_map(fm: m.FloorMap) -> dict[str, Any]:
    h, w = fm.occupancy.shape
    return {"floor_id": fm.floor_id, "resolution": fm.resolution, "origin": list(fm.origin),
            "height": h, "width": w,
            "occupancy": base64.b64encode(zlib.compress(fm.occupancy.tobytes())).decode(),
            "navigable": base64.b64encode(zlib.compress(
                fm.navigable.astype(np.uint8).tobytes())).decode(),
            **({} if fm.static is None else {"static": base64.b64encode(zlib.compress(
                fm.static.astype(np.uint8).tobytes())).decode()})}


def _unpack_map(d: dict[str, Any], path: Path) -> m.FloorMap:
    try:
        shape = (int(d["height"]), int(d["width"]))
        occ, nav, static = (np.frombuffer(zlib.decompress(base64.b64decode(d[k])),
                                          np.uint8).reshape(shape) if k in d else None
                            for k in ("occupancy", "navigable", "static"))
        if occ is None or nav is None:
            raise KeyError("occupancy" if occ is None else "navigable")
        return m.FloorMap(int(d["floor_id"]), float(d["resolution"]),
                          (float(d["origin"][0]), float(d["origin"][1])), occ.copy(),
                          nav.astype(bool), None if static is None else static.astype(bool))
    except (KeyError, TypeError, ValueError, IndexError, zlib.error) as exc:
        raise ValidationError(f"herodb_floor_maps: a floor map that cannot be read ({exc})",
                              path=str(path)) from None


def _floats(v) -> list[float]:
    return [float(x) for x in np.asarray(v, np.float64).reshape(-1)]


def import_dsg(db, path: Path, scene: str) -> int:
    """Read a Spark-DSG file and commit it as the next version of `scene`."""
    return db.write_scene(scene, read_dsg(path))
