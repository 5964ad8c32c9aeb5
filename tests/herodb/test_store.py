"""Store basics: write, read back, versions, deletes, schema version checks."""
from __future__ import annotations

import duckdb
import numpy as np
import pytest

import herodb
from factories import SPACE, small_house
from herodb.errors import FailedPrecondition, InvalidArgument, NotFound
from herodb.schema import SCHEMA_VERSION


@pytest.fixture
def db(tmp_path):
    with herodb.open(tmp_path / "db") as d:
        yield d


def test_open_creates_directory(tmp_path):
    path = tmp_path / "a" / "b"
    herodb.open(path).close()
    assert (path / "herodb.duckdb").is_file()


def test_write_and_read_back(db):
    assert db.write_scene("house", small_house()) == 1
    [info] = db.scenes()
    assert (info.name, info.current_version, info.versions) == ("house", 1, (1,))
    assert info.counts["objects"] == 4 and info.counts["rooms"] == 2
    # contains edges are derived: 1 building->floor, 2 floor->room, 4 room->object
    edges = db.sql("SELECT kind, count(*) AS n FROM edges GROUP BY kind ORDER BY kind")
    assert dict(zip(edges["kind"].to_pylist(), edges["n"].to_pylist())) == {
        "adjacent": 1, "contains": 7, "interacts": 2, "nav": 6}
    obj = db.sql("SELECT bbox_min, bbox_max FROM objects WHERE label = 'bed'").to_pylist()[0]
    assert obj == {"bbox_min": [5.5, 0.5, 0.0], "bbox_max": [7.5, 2.5, 0.6]}
    room = db.sql("SELECT polygon, area FROM rooms WHERE label = 'kitchen'").to_pylist()[0]
    assert room["polygon"] == [[0, 0], [4, 0], [4, 3], [0, 3]] and room["area"] == 12.0


def test_graph_round_trip(db):
    g = small_house(3)
    db.write_scene("house", g)
    back = db.scene("house").graph()
    assert back.objects == g.objects
    assert [r.polygon for r in back.rooms] == [r.polygon for r in g.rooms]
    assert back.navnodes == g.navnodes
    assert back.edges == g.edges
    np.testing.assert_array_equal(back.floor_maps[0].occupancy, g.floor_maps[0].occupancy)
    emb = back.embeddings[0]
    order = np.argsort(emb.node_ids)
    np.testing.assert_allclose(emb.vectors[order], g.embeddings[0].vectors, atol=1e-6)


def test_versions_stay_queryable_and_views_show_current(db):
    db.write_scene("house", small_house(0))
    db.write_scene("house", small_house(6))
    assert db.scene("house").version == 2
    assert db.scene("house", 1).counts()["objects"] == 4
    assert db.scene("house", 2).counts()["objects"] == 10
    assert db.sql("SELECT count(*) AS n FROM objects")["n"][0].as_py() == 10
    assert db.sql("SELECT count(*) AS n FROM store.objects")["n"][0].as_py() == 14
    with pytest.raises(NotFound, match="no version 3"):
        db.scene("house", 3)


def test_delete_version_and_scene_reclaim_vectors(db):
    db.write_scene("house", small_house(0))
    db.write_scene("house", small_house(6))
    db.write_scene("other", small_house(1))
    sid = db.scene("house").scene_id
    assert len(db.vectors.rows(SPACE, scene_id=sid, version=2)) == 12
    assert _stored_vector_rows(db, sid) == 12        # the 6 unchanged rows are shared
    db.delete_version("house", 2)
    assert db.scene("house").version == 1            # newest remaining becomes current
    assert _stored_vector_rows(db, sid) == 6         # what only version 2 read is gone
    assert db.scene("house").search(vector=[1, 0, 0, 0], layer="room", k=1)["node_id"][0] \
        .as_py() == 10
    db.delete_scene("house")
    assert [s.name for s in db.scenes()] == ["other"]
    assert len(db.vectors.rows(SPACE, scene_id=sid, version=1)) == 0
    assert db.sql("SELECT count(*) AS n FROM store.objects WHERE scene_id = ?",
                  params=[sid])["n"][0].as_py() == 0
    with pytest.raises(NotFound):
        db.delete_scene("house")


def _stored_vector_rows(db, sid: int) -> int:
    return db.vectors._space(SPACE).count_rows(f"scene_id = {sid}")


def test_deleting_last_version_deletes_scene(db):
    db.write_scene("house", small_house())
    db.delete_version("house", 1)
    assert db.scenes() == []


def test_versions_are_never_reused(db):
    db.write_scene("house", small_house())
    db.write_scene("house", small_house())
    db.delete_version("house", 2)
    assert db.write_scene("house", small_house()) == 3


def test_scene_without_name_needs_single_scene(db):
    db.write_scene("a", small_house())
    assert db.scene().name == "a"
    db.write_scene("b", small_house())
    with pytest.raises(InvalidArgument, match="holds 2"):
        db.scene()


def test_newer_schema_is_refused(tmp_path):
    path = tmp_path / "db"
    herodb.open(path).close()
    con = duckdb.connect(str(path / "herodb.duckdb"))
    con.execute("UPDATE store.schema_info SET value = ? WHERE key = 'schema_version'",
                [str(SCHEMA_VERSION + 1)])
    con.close()
    with pytest.raises(FailedPrecondition, match="newer than this HeroDB"):
        herodb.open(path)


def test_older_schema_without_migration_is_refused(tmp_path):
    path = tmp_path / "db"
    herodb.open(path).close()
    con = duckdb.connect(str(path / "herodb.duckdb"))
    con.execute("UPDATE store.schema_info SET value = '0' WHERE key = 'schema_version'")
    con.close()
    with pytest.raises(FailedPrecondition, match="no migration"):
        herodb.open(path)


def test_foreign_duckdb_file_is_refused(tmp_path):
    path = tmp_path / "db"
    path.mkdir()
    con = duckdb.connect(str(path / "herodb.duckdb"))
    con.execute("CREATE TABLE t (a INT)")
    con.close()
    with pytest.raises(FailedPrecondition, match="not a HeroDB one"):
        herodb.open(path)
