import numpy as np

import herodb
from herodb.model import PointSet
from herodb.schema import SCHEMA_VERSION
from ingest.pointsets import owners, point_sets


def test_points_are_owned_by_object_then_room_then_floor_and_averaged_per_voxel():
    xyz = np.array([[0.01, 0.01, 0.0], [0.03, 0.03, 0.0],     # one voxel of floor 7
                    [1.01, 0.0, 0.0], [1.02, 0.0, 0.0],       # room 8, same voxel
                    [1.2, 0.0, 0.0],                          # room 8, its own voxel
                    [1.03, 0.0, 0.0]])                        # object 9 inside room 8's voxel
    rgb = np.array([[0, 0, 0], [100, 50, 255], [10, 10, 10], [20, 20, 20], [1, 2, 3], [9, 9, 9]])
    owner = owners(np.zeros(6, int), [np.array([2, 3, 4, 5])], [np.array([5])], [7], [8], [9])
    assert owner.tolist() == [7, 7, 8, 8, 8, 9]
    sets = {p.node_id: p for p in point_sets(xyz, rgb, owner, 0.1)}
    assert sorted(sets) == [7, 8, 9]
    assert np.allclose(sets[7].xyz, [[0.02, 0.02, 0.0]]) and sets[7].rgb.tolist() == [[50, 25, 128]]
    assert len(sets[8].xyz) == 2 and sets[8].rgb.tolist() == [[15, 15, 15], [1, 2, 3]]
    assert sets[9].xyz.dtype == np.float32 and sets[9].rgb.dtype == np.uint8


def test_an_ingest_stores_points_for_objects_rooms_and_floors(house_result, tmp_path):
    result, _ = house_result
    g = result.graph
    owned = {p.node_id for p in g.points}
    assert {o.id for o in g.objects} <= owned and {r.id for r in g.rooms} <= owned
    voxel = g.params["geometry"]["voxel_size"]
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", g)
        scene = db.scene("house")
        obj = max(g.objects, key=lambda o: o.n_points)
        xyz, rgb = scene.points("object", obj.id)
        assert xyz.shape == rgb.shape and xyz.shape[1] == 3 and 0 < len(xyz) <= obj.n_points
        lo, hi = np.array(obj.bbox_min), np.array(obj.bbox_max)
        assert ((xyz >= lo - 1e-4) & (xyz <= hi + 1e-4)).all()
        # one point per voxel of the object's cloud points, coloured like them
        idx = result.objects.objects[g.objects.index(obj)].points_idx
        voxels = np.unique(np.floor(result.cloud.xyz[idx] / voxel).astype(int), axis=0)
        assert 0.9 * len(voxels) <= len(xyz) <= len(voxels)
        assert abs(rgb.mean() - result.cloud.rgb[idx].mean()) < 10
        everything = sum(len(scene.points(layer)[0]) for layer in ("object", "room", "floor"))
        assert everything == sum(len(p.xyz) for p in g.points) < len(result.cloud)
        assert scene.counts()["points"] == len(g.points)


def test_points_travel_in_bundles_and_are_validated(tmp_path):
    from tests.factories import small_house
    import pytest
    from herodb.errors import NotFound, ValidationError

    g = small_house()
    g.points = [PointSet(20, np.array([[1.0, 2.5, 0.5], [1.1, 2.4, 1.0]]), np.array([[9, 8, 7]] * 2)),
                PointSet(10, np.zeros((1, 3)), np.full((1, 3), 255))]
    with herodb.open(tmp_path / "a") as db:
        db.write_scene("h", g)
        db.export_scene("h", tmp_path / "bundle")
        xyz, rgb = db.scene("h").points("object", 20)
        assert xyz.tolist() == [[1.0, 2.5, 0.5], [np.float32(1.1), np.float32(2.4), 1.0]]
        assert rgb.tolist() == [[9, 8, 7]] * 2
        assert db.scene("h").points("object", 21)[0].shape == (0, 3)   # an object without points
        with pytest.raises(NotFound):
            db.scene("h").points("object", 10)                        # 10 is a room
        for bad, field in ((PointSet(30, np.zeros((1, 3)), np.zeros((1, 3), int)), "node_id"),
                           (PointSet(20, np.zeros((2, 3)), np.zeros((1, 3), int)), "rgb"),
                           (PointSet(20, np.full((1, 3), np.nan), np.zeros((1, 3), int)), "xyz"),
                           (PointSet(20, np.zeros((1, 3)), np.full((1, 3), 256)), "rgb")):
            g.points = [bad]
            with pytest.raises(ValidationError, match=field):
                db.write_scene("h", g)
        assert db.scene("h").version == 1
    with herodb.open(tmp_path / "b") as db:
        db.import_scene(tmp_path / "bundle")
        assert db.scene("h").points("room", 10)[1].tolist() == [[255, 255, 255]]


def test_a_schema_2_database_gains_the_points_table(tmp_path):
    import duckdb
    from tests.factories import small_house

    with herodb.open(tmp_path / "db") as db:
        db.write_scene("h", small_house())
    con = duckdb.connect(str(tmp_path / "db" / "herodb.duckdb"))
    con.execute("DROP VIEW main.points; DROP VIEW store.points; DROP TABLE store.points_rows; "
                "UPDATE store.schema_info SET value = '2' WHERE key = 'schema_version'")
    con.close()
    with herodb.open(tmp_path / "db") as db:
        assert db.scene("h").points("object")[0].shape == (0, 3)
        assert db.sql("SELECT value FROM store.schema_info WHERE key = 'schema_version'"
                      ).column(0).to_pylist() == [str(SCHEMA_VERSION)]


def test_points_follow_a_moved_object_and_leave_with_a_removed_one(tmp_path):
    from tests.factories import small_house

    g = small_house()
    g.points = [PointSet(21, np.array([[2.0, 1.5, 0.4], [2.2, 1.4, 0.6]]), np.full((2, 3), 7)),
                PointSet(22, np.array([[6.5, 1.5, 0.3]]), np.full((1, 3), 9))]
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", g)
        db.update("house", [{"op": "move_object", "object_id": 21, "centroid": [6.0, 0.8, 0.4]}])
        xyz, _ = db.scene("house").points("object", 21)
        assert np.allclose(xyz, [[6.0, 0.8, 0.4], [6.2, 0.7, 0.6]], atol=1e-6)
        db.update("house", [{"op": "remove_object", "object_id": 22}])
        scene = db.scene("house")
        assert scene.counts()["points"] == 1 and len(scene.points("object")[0]) == 2
        assert len(db.scene("house", version=1).points("object", 22)[0]) == 1   # history kept
