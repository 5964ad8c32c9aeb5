"""Spark-DSG in and out, read back with the reference library (`spark_dsg`)."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import spark_dsg as dsg

import herodb
from factories import small_house
from herodb.dsg import export_dsg, read_dsg
from herodb.errors import InvalidArgument, ValidationError
from herodb.model import Edge

LAYERS = {"objects": dsg.DsgLayers.OBJECTS, "navnodes": dsg.DsgLayers.PLACES,
          "rooms": dsg.DsgLayers.ROOMS, "buildings": dsg.DsgLayers.BUILDINGS}


def dsg_edges(G) -> set[tuple[int, int]]:
    """Undirected edges as (HeroDB id, HeroDB id) pairs, smaller first."""
    out = set()
    for e in G.edges:
        a, b = (G.get_node(v).id.category_id for v in (e.source, e.target))
        out.add((min(a, b), max(a, b)))
    return out


def herodb_edges(g) -> set[tuple[int, int]]:
    """What the export must carry: every stored edge, room/building parents, place links."""
    floor_building = {f.id: f.building_id for f in g.floors}
    pairs = [(e.src, e.dst) for e in g.edges]
    pairs += [(floor_building[r.floor_id], r.id) for r in g.rooms]
    pairs += [(o.room_id if o.room_id is not None else floor_building[o.floor_id], o.id)
              for o in g.objects]
    pairs += [(n.room_id, n.id) for n in g.navnodes if n.room_id is not None]
    pairs += [(n.id, n.object_id) for n in g.navnodes if n.object_id is not None]
    return {(min(a, b), max(a, b)) for a, b in pairs}


def _without_floor_id(meta: dict) -> dict:
    return {k: v for k, v in meta.items() if k != "floor_id"}


@pytest.mark.parametrize("suffix", [".json", ".sparkdsg"])
def test_export_load_import_round_trip(tmp_path, suffix):
    with herodb.open(tmp_path / "db") as db:
        house = small_house()
        house.edges.append(Edge(20, 21, "adjacent", 1.5))          # fridge beside table
        db.write_scene("house", house)
        scene = db.scene("house")
        g = scene.graph()
        out = export_dsg(scene, tmp_path / f"house{suffix}")
        G = dsg.DynamicSceneGraph.load(str(out))
        for table, layer in LAYERS.items():
            assert G.get_layer(layer).num_nodes() == len(getattr(g, table)), table
        assert dsg_edges(G) == herodb_edges(g)
        objects = G.get_layer(dsg.DsgLayers.OBJECTS)
        assert [(G.get_node(e.source).id.category_id, G.get_node(e.target).id.category_id)
                for e in objects.edges] == [(20, 21)]
        carton = G.get_node(dsg.NodeSymbol("O", 23)).attributes
        assert carton.metadata.get()["movable"] is True and carton.name == "carton"
        assert carton.metadata.get()["interaction_cost"] == 2.0
        assert np.allclose(carton.bounding_box.min, [3.6, 1.3, 0.0])
        assert G.get_labelspace(2, 0).get_category(
            carton.semantic_label) == "carton"
        assert G.get_node(dsg.NodeSymbol("p", 50)).attributes.metadata.get()["kind"] == \
            "interactive"

        back = read_dsg(out)
        version = db.write_scene("again", back)
        again = db.scene("again", version)
        counts, original = again.counts(), scene.counts()
        for table in ("buildings", "floors", "rooms", "objects", "navnodes", "edges",
                      "floor_maps"):
            assert counts[table] == original[table], table
        assert again.table("floor_maps").to_pylist() == scene.table("floor_maps").to_pylist()
        assert back.stats["dsg"]["floor_maps"] == {"2": "stored in the file"}
        key = lambda e: (e["src"], e["dst"], e["kind"], e["via_object"])   # noqa: E731
        assert sorted(map(key, again.table("edges").to_pylist())) == \
            sorted(map(key, scene.table("edges").to_pylist()))
        for table in ("rooms", "objects", "navnodes", "floors"):
            assert again.table(table).to_pylist() == scene.table(table).to_pylist(), table
        # and out again: the same graph
        G2 = dsg.DynamicSceneGraph.load(str(export_dsg(again, tmp_path / f"again{suffix}")))
        assert dsg_edges(G2) == dsg_edges(G) and G2.num_nodes() == G.num_nodes()
        # paths plan on the imported places, moving the carton in the doorway
        p = again.plan_path((0.5, 1.5, 0), (7.5, 1.5, 0))
        assert p.reachable and [i.object_id for i in p.interactions] == [23]
        refined = again.plan_path((0.5, 1.5, 0), (7.5, 1.5, 0), refine=True)
        assert refined.refined and not refined.refine_failed


def hydra_like(path, mesh: bool = False) -> None:
    """A graph as Hydra writes it: no HeroDB metadata, objects under places, labels in a
    labelspace, rooms with boxes, a building, place edges without weights; with `mesh`, a
    mesh: a floor at z = 0 over x -0.5..4.5, y -1..1 (grey) and a wall along y = 1.02 (red)."""
    G = dsg.DynamicSceneGraph()
    if mesh:
        fx, fy = np.meshgrid(np.arange(-0.5, 4.5, 0.04), np.arange(-1.0, 1.0, 0.04))
        wx, wz = np.meshgrid(np.arange(-0.5, 4.5, 0.04), np.arange(0.0, 1.2, 0.04))
        xyz = np.r_[np.column_stack([fx.ravel(), fy.ravel(), np.zeros(fx.size)]),
                    np.column_stack([wx.ravel(), np.full(wx.size, 1.02), wz.ravel()])]
        rgb = np.r_[np.full((fx.size, 3), 0.5), np.tile([0.9, 0.1, 0.1], (wx.size, 1))]
        m = dsg.Mesh()
        m.set_vertices(np.column_stack([xyz, rgb]).T)
        G.mesh = m
    G.set_labelspace(dsg.Labelspace({3: "chair", 8: "box"}), 2, 0)
    G.set_labelspace(dsg.Labelspace({1: "kitchen"}), 4, 0)
    b = dsg.SemanticNodeAttributes()
    b.position = np.array([2.0, 0.0, 0.0])
    G.add_node(dsg.DsgLayers.BUILDINGS, dsg.NodeSymbol("B", 0), b)
    room = dsg.RoomNodeAttributes()
    room.position = np.array([2.0, 0.0, 1.0])
    room.bounding_box = dsg.BoundingBox(np.array([5, 2, 2], np.float32),
                                        np.array([2, 0, 1], np.float32))
    room.semantic_label = 1
    G.add_node(dsg.DsgLayers.ROOMS, dsg.NodeSymbol("R", 0), room)
    G.insert_edge(dsg.NodeSymbol("B", 0), dsg.NodeSymbol("R", 0))
    for i in range(5):
        p = dsg.PlaceNodeAttributes()
        p.position = np.array([float(i), 0.0, 0.5])
        p.distance = 0.6
        G.add_node(dsg.DsgLayers.PLACES, dsg.NodeSymbol("p", i), p)
        G.insert_edge(dsg.NodeSymbol("R", 0), dsg.NodeSymbol("p", i))
        if i:
            G.insert_edge(dsg.NodeSymbol("p", i - 1), dsg.NodeSymbol("p", i))
    for i, (label, x) in enumerate([(3, 1.0), (8, 3.0)]):
        o = dsg.ObjectNodeAttributes()
        o.position = np.array([x, 0.8, 0.4])
        o.bounding_box = dsg.BoundingBox(np.array([0.4, 0.4, 0.8], np.float32),
                                         np.array([x, 0.8, 0.4], np.float32))
        o.semantic_label = label
        G.add_node(dsg.DsgLayers.OBJECTS, dsg.NodeSymbol("O", i), o)
        G.insert_edge(dsg.NodeSymbol("p", int(x)), dsg.NodeSymbol("O", i))
    G.insert_edge(dsg.NodeSymbol("O", 0), dsg.NodeSymbol("O", 1))
    agent = dsg.AgentNodeAttributes()                 # a robot pose: layer 2, partition 1
    G.add_node(dsg.LayerKey(2, 1), dsg.NodeSymbol("a", 0), agent)
    G.insert_edge(dsg.NodeSymbol("a", 0), dsg.NodeSymbol("p", 0))
    G.save(str(path))


def test_a_hydra_graph_imports_with_labels_rooms_and_a_plannable_nav_graph(tmp_path):
    hydra_like(tmp_path / "hydra.sparkdsg")
    r = subprocess.run([sys.executable, "-m", "herodb.cli", "import-dsg",
                        str(tmp_path / "hydra.sparkdsg"), "--db", str(tmp_path / "db"),
                        "--scene", "hydra", "--format", "json"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    # what cannot be kept is reported, not silently lost
    assert json.loads(r.stdout)["skipped"] == {"layer 2[1] nodes": 1,
                                               "edges to nodes not imported": 1,
                                               "p-O edges of free places": 2}
    out = json.loads(r.stdout)
    assert out["floor_maps"] == 1 and list(out["floor_map_sources"].values()) == [
        "derived from the free radii of 5 places"]
    with herodb.open(tmp_path / "db") as db:
        scene = db.scene("hydra")
        g = scene.graph()
        # symbol indices collide across layers (O0, p0, R0, B0): fresh ids, unique
        assert len({x.id for x in g.buildings + g.floors + g.rooms + g.objects + g.navnodes}) \
            == 1 + 1 + 1 + 2 + 5
        assert [o.label for o in g.objects] == ["chair", "box"]
        room = g.rooms[0]
        assert room.label == "kitchen" and room.area == pytest.approx(10.0)
        assert all(o.room_id == room.id for o in g.objects)       # via their places
        assert all(n.room_id == room.id and n.clearance == pytest.approx(0.6)
                   for n in g.navnodes)
        assert g.floors[0].z_floor == pytest.approx(0.4)
        assert sorted(e.length for e in g.edges if e.kind == "nav") == [1.0] * 4
        p = scene.plan_path((0, 0, 0.5), (4, 0, 0.5))
        assert p.reachable and p.length == pytest.approx(4.0)
        chair, box = (o.id for o in g.objects)
        assert [(e.src, e.dst, e.kind) for e in g.edges if e.kind == "adjacent"] == \
            [(chair, box, "adjacent")]                          # the object-object edge
        rows = db.query("USE SCENE hydra MATCH (a:Object)-[:ADJACENT]->(b:Object) "
                        "RETURN a.label AS a, b.label AS b").to_pylist()
        assert sorted((r["a"], r["b"]) for r in rows) == [("box", "chair"), ("chair", "box")]
        # a floor map from the places' free radii: free round them, the objects occupied
        [floor] = g.floors
        assert scene.stats["dsg"]["floor_maps"] == {
            str(floor.id): "derived from the free radii of 5 places"}
        fmap = scene.floor_map(floor.id)

        def at(x, y):
            c, r = ((np.array([x, y]) - fmap.origin) // fmap.resolution).astype(int)
            return fmap.occupancy[r, c]
        assert at(2.0, 0.0) == 0 and at(1.0, 0.8) == 1 and at(2.0, 0.9) == 255
        refined = scene.plan_path((0, 0, 0.5), (4, 0, 0.5), refine=True)
        assert refined.refined and not refined.refine_failed
        assert refined.length == pytest.approx(4.0, abs=0.3)
        db.update("hydra", [{"op": "remove_object", "object_id": chair}])   # takes its edges
        assert not [e for e in db.scene("hydra").graph().edges if e.kind == "adjacent"]
    r = subprocess.run([sys.executable, "-m", "herodb.cli", "render", "hydra", "--db",
                        str(tmp_path / "db"), "--path", "0,0,0.5:4,0,0.5", "--out",
                        str(tmp_path / "hydra.png")], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "hydra.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_places_without_free_radii_give_no_floor_map_and_refine_says_so(tmp_path):
    G = dsg.DynamicSceneGraph()
    for i in range(3):
        p = dsg.PlaceNodeAttributes()
        p.position = np.array([float(i), 0.0, 0.0])       # distance stays 0
        G.add_node(dsg.DsgLayers.PLACES, dsg.NodeSymbol("p", i), p)
        if i:
            G.insert_edge(dsg.NodeSymbol("p", i - 1), dsg.NodeSymbol("p", i))
    G.save(str(tmp_path / "bare.json"))
    with herodb.open(tmp_path / "db") as db:
        version = db.write_scene("bare", read_dsg(tmp_path / "bare.json"))
        scene = db.scene("bare", version)
        [(floor, why)] = scene.stats["dsg"]["floor_maps"].items()
        assert why == ("none: no place on this floor has a free radius (distance) and no "
                       "mesh vertex lies at its floor level")
        assert scene.counts()["floor_maps"] == 0
        p = scene.plan_path((0, 0, 0), (2, 0, 0), refine=True)
        assert p.reachable and p.length == pytest.approx(2.0) and p.refine_failed
        assert not p.refined and f"no floor map for floor {floor}" in p.message


def test_bad_files_are_refused_with_their_path(tmp_path):
    with pytest.raises(InvalidArgument, match="not found"):
        read_dsg(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"nodes": 3')
    with pytest.raises(ValidationError, match="bad.json"):
        read_dsg(bad)
    r = subprocess.run([sys.executable, "-m", "herodb.cli", "import-dsg", str(bad), "--db",
                        str(tmp_path / "db"), "--scene", "x"], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and "bad.json" in r.stderr
    with herodb.open(tmp_path / "db") as db:
        assert db.scenes() == []
        db.write_scene("h", small_house())
        export_dsg(db.scene("h"), tmp_path / "h.json")
        with pytest.raises(InvalidArgument, match="exists"):
            export_dsg(db.scene("h"), tmp_path / "h.json")


def test_a_mesh_gives_the_floor_its_height_a_floor_map_and_stored_points(tmp_path):
    hydra_like(tmp_path / "mesh.sparkdsg", mesh=True)
    with herodb.open(tmp_path / "db") as db:
        version = db.write_scene("m", read_dsg(tmp_path / "mesh.sparkdsg"))
        scene = db.scene("m", version)
        g = scene.graph()
        [floor] = g.floors
        assert floor.z_floor == pytest.approx(0.0)               # the mesh's floor, not 0.4
        assert "and " in scene.stats["dsg"]["floor_maps"][str(floor.id)]
        fmap = scene.floor_map(floor.id)

        def at(x, y):
            c, r = ((np.array([x, y]) - fmap.origin) // fmap.resolution).astype(int)
            return fmap.occupancy[r, c]
        assert at(2.0, -0.9) == 0                # floor vertices, far from every place
        assert at(2.0, 1.02) == 1                # the wall
        assert at(1.0, 0.8) == 1                 # the chair's box
        # points: the floor in the room's outline is the room's, the wall outside it the
        # floor's, what is in the boxes the objects'
        room_xyz, room_rgb = scene.points("room")
        assert len(room_xyz) > 1000 and np.all(np.abs(room_rgb.astype(int) - 127) <= 1)
        assert np.all(np.abs(room_xyz[:, 1]) <= 1.0) and np.all(room_xyz[:, 2] < 0.05)
        wall_xyz, wall_rgb = scene.points("floor")
        assert len(wall_xyz) > 100 and np.allclose(wall_xyz[:, 1], 1.02)
        assert np.all(np.abs(wall_rgb.astype(int) - [229, 25, 25]) <= 1)
        chair = g.objects[0]
        xyz, _ = scene.points("object", chair.id)
        assert len(xyz) and np.all(xyz >= np.asarray(chair.bbox_min) - 1e-6)
        assert np.all(xyz <= np.asarray(chair.bbox_max) + 1e-6)
        refined = scene.plan_path((0, 0, 0.5), (4, 0, 0.5), refine=True)
        assert refined.refined and not refined.refine_failed
