"""PLY / GLB / GeoJSON exports, read back with the libraries that wrote them."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh
from plyfile import PlyData

import herodb
from factories import small_house
from herodb.errors import FailedPrecondition, InvalidArgument
from herodb.export_formats import export_as
from herodb.model import PointSet


@pytest.fixture
def db(tmp_path):
    g = small_house()
    rng = np.random.default_rng(1)
    g.points = [PointSet(22, rng.uniform([5.5, 0.5, 0], [7.5, 2.5, 0.6], (40, 3)),
                         rng.integers(0, 256, (40, 3))),
                PointSet(10, rng.uniform([0, 0, 0], [4, 3, 2.7], (25, 3)),
                         np.full((25, 3), 128)),
                PointSet(2, np.array([[9.0, 9.0, 0.0]]), np.array([[1, 2, 3]]))]
    with herodb.open(tmp_path / "db") as d:
        d.write_scene("house", g)
        yield d


def test_ply_holds_every_stored_point_with_its_node(db, tmp_path):
    scene = db.scene("house")
    v = PlyData.read(str(export_as(scene, tmp_path / "h.ply", "ply")))["vertex"].data
    assert len(v) == 66
    for layer, code in (("object", 0), ("room", 1), ("floor", 2)):
        for node in {int(n) for n in v["node_id"][v["layer"] == code]}:
            xyz, rgb = scene.points(layer, node)
            mine = v[v["node_id"] == node]
            assert np.array_equal(np.column_stack([mine["x"], mine["y"], mine["z"]]), xyz)
            assert np.array_equal(np.column_stack([mine["red"], mine["green"], mine["blue"]]),
                                  rgb)
    assert sorted(set(v["node_id"].tolist())) == [2, 10, 22]


def test_glb_has_the_layers_as_named_nodes(db, tmp_path):
    scene = db.scene("house")
    glb = trimesh.load(str(export_as(scene, tmp_path / "h.glb", "glb")), force="scene")
    children = glb.graph.transforms.children
    assert sorted(children[glb.graph.base_frame]) == ["floors", "navigation", "objects",
                                                     "rooms"]
    assert "object 22 bed" in children["objects"] and "room 10 kitchen" in children["rooms"]
    assert "object 23 box movable" in children["objects"]
    bed = glb.geometry["object 22 bed"]
    xyz, rgb = scene.points("object", 22)
    assert np.allclose(bed.vertices, xyz) and np.array_equal(bed.colors[:, :3], rgb)
    outline = glb.geometry["room 11 outline"]
    assert np.allclose(np.unique(outline.vertices[:, :2], axis=0),
                       np.unique(np.array(scene.table("rooms").to_pylist()[1]["polygon"]),
                                 axis=0))
    assert len(glb.geometry["nav nodes"].vertices) == 9
    assert len(glb.geometry["nav edges"].vertices) == 2 * 8       # one segment per edge


def test_geojson_polygons_are_the_stored_ones(db, tmp_path):
    scene = db.scene("house")
    doc = json.loads(export_as(scene, tmp_path / "h.geojson", "geojson").read_text())
    assert doc["type"] == "FeatureCollection"
    rooms = {f["id"]: f for f in doc["features"] if f["properties"]["layer"] == "room"}
    for r in scene.table("rooms").to_pylist():
        ring = rooms[r["room_id"]]["geometry"]["coordinates"][0]
        assert ring[0] == ring[-1] and ring[:-1] == r["polygon"]
        assert rooms[r["room_id"]]["properties"]["label"] == r["label"]
    floor = next(f for f in doc["features"] if f["properties"]["layer"] == "floor")
    from shapely.geometry import shape
    assert shape(floor["geometry"]).area == pytest.approx(24.0)   # both rooms, 8 x 3 m
    assert floor["properties"]["level"] == 0


def test_cli_export_as_and_the_bundle_without_it(db, tmp_path):
    path = db.path
    db.close()
    base = [sys.executable, "-m", "herodb.cli", "export", "house"]
    r = subprocess.run([*base, str(tmp_path / "out.ply"), "--as", "ply", "--db", str(path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert PlyData.read(str(tmp_path / "out.ply"))["vertex"].count == 66
    r = subprocess.run([*base, str(tmp_path / "out.ply"), "--as", "ply", "--db", str(path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "exists" in r.stderr
    r = subprocess.run([*base, str(tmp_path / "bundle"), "--db", str(path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and (tmp_path / "bundle" / "manifest.json").is_file()
    assert (tmp_path / "bundle" / "tables" / "points.parquet").is_file()


def test_a_scene_without_points_has_no_ply(tmp_path):
    with herodb.open(tmp_path / "db") as d:
        d.write_scene("bare", small_house())
        with pytest.raises(FailedPrecondition, match="no points"):
            export_as(d.scene("bare"), tmp_path / "x.ply", "ply")
        assert not (tmp_path / "x.ply").exists() and not (tmp_path / "x.ply.partial").exists()
        with pytest.raises(InvalidArgument, match="format"):
            export_as(d.scene("bare"), tmp_path / "x.obj", "obj")
        # the GLB still carries outlines, boxes and the nav graph
        glb = trimesh.load(str(export_as(d.scene("bare"), tmp_path / "x.glb", "glb")),
                           force="scene")
        assert "room 10 outline" in glb.geometry
