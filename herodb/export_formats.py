"""A stored scene version as files other tools open: coloured points as PLY (plyfile), the
layers as named nodes of a GLB (trimesh), room and floor outlines as GeoJSON. Coordinates
stay in the scene's frame (metres, z up)."""
from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from herodb.errors import FailedPrecondition, InvalidArgument
from herodb.model import POINT_LAYERS

if TYPE_CHECKING:
    from herodb.scene import Scene

LAYER_CODE = {layer: i for i, layer in enumerate(POINT_LAYERS)}   # object 0, room 1, floor 2


def export_as(scene: "Scene", out: Path, fmt: str) -> Path:
    """Write `out` in format ply, glb or geojson (through a temporary file, so a failure
    leaves nothing behind)."""
    writers: dict[str, Callable[["Scene", Path], None]] = {
        "ply": write_ply, "glb": write_glb, "geojson": write_geojson}
    if fmt not in writers:
        raise InvalidArgument(f"unknown export format {fmt!r}; formats: {', '.join(writers)}",
                              field="as")
    if out.exists():
        raise InvalidArgument("output already exists; choose a new path", path=str(out))
    tmp = out.with_name(out.name + ".partial")
    try:
        writers[fmt](scene, tmp)
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


def _point_rows(scene: "Scene") -> list[tuple[str, int, np.ndarray, np.ndarray]]:
    """(layer, node id, xyz, rgb) of every stored point set."""
    rows = scene.table("points").select(["layer", "node_id"]).to_pylist()
    if not rows:
        raise FailedPrecondition(f"scene {scene.name!r} v{scene.version} stores no points "
                                 "(a graph without geometry, or written before points existed)")
    return [(r["layer"], r["node_id"], *scene.points(r["layer"], r["node_id"])) for r in rows]


def write_ply(scene: "Scene", out: Path) -> None:
    """Binary PLY: x, y, z (float), red, green, blue (uchar), node_id (int), layer (uchar:
    0 object, 1 room structure, 2 floor)."""
    from plyfile import PlyData, PlyElement

    rows = _point_rows(scene)
    if max(r[1] for r in rows) >= 1 << 31:
        raise FailedPrecondition("node ids past 2^31 do not fit a PLY int property")
    n = sum(len(r[2]) for r in rows)
    v = np.empty(n, [("x", "f4"), ("y", "f4"), ("z", "f4"), ("red", "u1"), ("green", "u1"),
                     ("blue", "u1"), ("node_id", "i4"), ("layer", "u1")])
    at = 0
    for layer, node, xyz, rgb in rows:
        s = slice(at, at + len(xyz))
        for k, c in enumerate("xyz"):
            v[c][s] = xyz[:, k]
        for k, c in enumerate(("red", "green", "blue")):
            v[c][s] = rgb[:, k]
        v["node_id"][s], v["layer"][s] = node, LAYER_CODE[layer]
        at += len(xyz)
    PlyData([PlyElement.describe(v, "vertex")], text=False,
            comments=[f"herodb scene {scene.name} version {scene.version}"]).write(str(out))


def write_glb(scene: "Scene", out: Path) -> None:
    """GLB whose top nodes are the layers (floors, rooms, objects, navigation); each room and
    object is a child node named `<layer> <id> <label>` holding its points; room outlines,
    object boxes and the nav graph are line sets."""
    import trimesh

    glb = trimesh.Scene()
    for layer in ("floors", "rooms", "objects", "navigation"):
        glb.graph.update(frame_from=glb.graph.base_frame, frame_to=layer)
    z_of = {f["floor_id"]: f["z_floor"] for f in scene.table("floors").to_pylist()}
    label = {r["room_id"]: r["label"] for r in scene.table("rooms").to_pylist()}
    label |= {o["object_id"]: o["label"] for o in scene.table("objects").to_pylist()}
    for layer, node, xyz, rgb in (_point_rows(scene) if scene.counts()["points"] else []):
        name = f"{layer} {node} {label.get(node) or ''}".strip()
        colours = np.hstack([rgb, np.full((len(rgb), 1), 255, np.uint8)])
        glb.add_geometry(trimesh.PointCloud(xyz, colors=colours), node_name=name,
                         geom_name=name, parent_node_name=f"{layer}s")
    for r in scene.table("rooms").to_pylist():
        ring = np.asarray(r["polygon"] + r["polygon"][:1], np.float64)
        ring = np.column_stack([ring, np.full(len(ring), z_of[r["floor_id"]])])
        name = f"room {r['room_id']} outline"
        glb.add_geometry(trimesh.load_path(ring), node_name=name, geom_name=name,
                         parent_node_name="rooms")
    for o in scene.table("objects").to_pylist():
        box = trimesh.creation.box(bounds=[o["bbox_min"], o["bbox_max"]])
        segs = box.vertices[box.edges_unique]
        name = f"object {o['object_id']} box" + (" movable" if o["movable"] else "")
        glb.add_geometry(trimesh.load_path(segs), node_name=name, geom_name=name,
                         parent_node_name="objects")
    nodes = scene.table("navnodes").to_pydict()
    if nodes["navnode_id"]:
        at = {n: i for i, n in enumerate(nodes["navnode_id"])}
        xyz = np.column_stack([nodes["x"], nodes["y"], nodes["z"]])
        edges = [(e["src"], e["dst"]) for e in scene.table("edges").to_pylist()
                 if e["kind"] in ("nav", "stairs", "interacts")]
        colours = np.array([[220, 30, 30, 255] if k == "interactive" else [30, 90, 220, 255]
                            for k in nodes["kind"]], np.uint8)
        glb.add_geometry(trimesh.PointCloud(xyz, colors=colours), node_name="nav nodes",
                         geom_name="nav nodes", parent_node_name="navigation")
        if edges:
            segs = np.stack([[xyz[at[a]], xyz[at[b]]] for a, b in edges])
            glb.add_geometry(trimesh.load_path(segs), node_name="nav edges",
                             geom_name="nav edges", parent_node_name="navigation")
    out.write_bytes(glb.export(file_type="glb"))


def write_geojson(scene: "Scene", out: Path) -> None:
    """A FeatureCollection: one Polygon per room (its stored outline) and one (Multi)Polygon
    per floor (the union of its rooms; null geometry for a floor without rooms). Coordinates
    are the scene's metres, not WGS84; the `herodb` member says so."""
    from shapely.geometry import Polygon, mapping
    from shapely.ops import unary_union

    rooms = scene.table("rooms").to_pylist()
    features = []
    for f in sorted(scene.table("floors").to_pylist(), key=lambda f: f["level"]):
        mine = [Polygon(r["polygon"]).buffer(0) for r in rooms if r["floor_id"] == f["floor_id"]]
        features.append({"type": "Feature", "id": f["floor_id"],
                         "geometry": mapping(unary_union(mine)) if mine else None,
                         "properties": {"layer": "floor", "node_id": f["floor_id"],
                                        "level": f["level"], "name": f["name"],
                                        "z_floor": f["z_floor"], "z_ceiling": f["z_ceiling"]}})
    for r in rooms:
        ring = [list(map(float, p)) for p in r["polygon"]]
        features.append({"type": "Feature", "id": r["room_id"],
                         "geometry": {"type": "Polygon", "coordinates": [ring + ring[:1]]},
                         "properties": {"layer": "room", "node_id": r["room_id"],
                                        "floor_id": r["floor_id"], "label": r["label"],
                                        "caption": r["caption"], "area": r["area"]}})
    doc = {"type": "FeatureCollection", "features": features,
           "herodb": {"scene": scene.name, "version": scene.version, "frame_id": "map",
                      "units": "m", "crs": "the scene's local frame (x, y), not WGS84"}}
    out.write_text(json.dumps(doc, indent=1))
