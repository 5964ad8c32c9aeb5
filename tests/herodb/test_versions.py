"""Versions that cost what changed: delta rows, old versions unchanged, the schema-1 migration,
compaction, and several handles on one directory writing at once."""
from __future__ import annotations

import threading

import duckdb
import lancedb
import pyarrow as pa
import pytest

import herodb
from factories import SPACE, small_house
from herodb.schema import OPEN, SCHEMA_VERSION, TABLES, V1_TABLES


def _snapshot(db: herodb.Database, name: str, version: int) -> dict:
    scene = db.scene(name, version)
    snap = {t: scene.table(t).to_pylist() for t in TABLES}
    es = scene.embedding_set(SPACE)
    snap["vectors"] = sorted(zip(es.node_ids.tolist(), es.vectors.tolist()))
    return snap


def _stored_rows(db: herodb.Database, table: str) -> int:
    return db.sql(f"SELECT count(*) AS n FROM store.{table}_rows")["n"][0].as_py()


def test_a_version_stores_only_what_changed(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        base = small_house(200)
        db.write_scene("house", base)
        v1 = _snapshot(db, "house", 1)
        objects, edges = _stored_rows(db, "objects"), _stored_rows(db, "edges")
        vectors = db.vectors._space(SPACE).count_rows()
        changed = small_house(200)
        changed.objects[3].label = "crate"                     # one object row
        db.write_scene("house", changed)
        assert _stored_rows(db, "objects") == objects + 1
        assert _stored_rows(db, "edges") == edges              # contains edges did not change
        assert db.vectors._space(SPACE).count_rows() == vectors + 1  # its text changed
        assert _snapshot(db, "house", 1) == v1                 # byte for byte as it was
        v2 = db.scene("house", 2)
        assert {r["object_id"]: r["label"] for r in v2.table("objects").to_pylist()}[
            changed.objects[3].id] == "crate"
        # the per-version views and the current views agree with the scene API
        assert db.sql("SELECT count(*) AS n FROM store.objects WHERE version = 1")["n"][0] \
            .as_py() == len(base.objects)
        assert db.sql("SELECT label FROM objects WHERE object_id = ?",
                      params=[changed.objects[3].id])["label"].to_pylist() == ["crate"]
        assert db.sql("SELECT label FROM store.objects WHERE version = 1 AND object_id = ?",
                      params=[changed.objects[3].id])["label"].to_pylist() == [
            base.objects[3].label]
        # HQL reads the old version exactly
        old = db.query("USE SCENE 'house' VERSION 1 MATCH (o:Object) WHERE o.id = $id "
                       "RETURN o.label",
                       {"id": changed.objects[3].id})
        assert old.column(0).to_pylist() == [base.objects[3].label]
        changes = db.sql("SELECT changes FROM store.scene_versions WHERE version = 2"
                         )["changes"][0].as_py()
        assert '"nodes": [' + str(changed.objects[3].id) + "]" in changes


def test_compact_keeps_the_newest_versions_exactly(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        for i in range(5):
            g = small_house(30)
            g.objects[0].label = f"fridge {i}"
            db.write_scene("house", g)
        keep = {v: _snapshot(db, "house", v) for v in (4, 5)}
        before = _stored_rows(db, "objects")
        assert db.compact("house", keep=2) == {"versions": 3, "rows": 3}
        assert db.scenes()[0].versions == (4, 5)
        assert _stored_rows(db, "objects") == before - 3
        assert {v: _snapshot(db, "house", v) for v in (4, 5)} == keep
        assert db.compact("house", keep=2) == {"versions": 0, "rows": 0}
        with pytest.raises(herodb.errors.InvalidArgument, match="keep"):
            db.compact("house", keep=0)
        # the next write is still a delta on the current version
        g = small_house(30)
        g.objects[0].label = "fridge 5"
        assert db.write_scene("house", g) == 6
        assert _stored_rows(db, "objects") == before - 3 + 1


def test_deleting_the_newest_version_then_writing_copies_the_current_one(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", small_house(5))
        db.write_scene("house", small_house(6))
        v1 = _snapshot(db, "house", 1)
        db.delete_version("house", 2)
        assert db.write_scene("house", small_house(7)) == 3
        assert _snapshot(db, "house", 1) == v1
        assert db.scene("house").counts()["objects"] == 11
        assert db.scene("house", 3).table("objects").num_rows == 11


def _downgrade_to_schema_1(path) -> None:
    """Rewrite a schema-2 directory the way schema 1 stored it: a full copy of every version,
    and vector tables without `to_version`."""
    con = duckdb.connect(str(path / "herodb.duckdb"))
    versions = con.execute("SELECT scene_id, version FROM store.scene_versions").fetchall()
    con.execute("DROP VIEW main.nodes; DROP VIEW store.nodes")
    for t in V1_TABLES:
        con.execute(f"CREATE TABLE store.{t}_v1 AS SELECT * FROM store.{t}")
        con.execute(f"DROP VIEW main.{t}; DROP VIEW store.{t}; DROP TABLE store.{t}_rows")
        con.execute(f"ALTER TABLE store.{t}_v1 RENAME TO {t}")
    # schema 1 had no points table (it came with schema 3) and no static floor-map layer (4)
    con.execute("ALTER TABLE store.floor_maps DROP COLUMN static")
    con.execute("DROP VIEW main.points; DROP VIEW store.points; DROP TABLE store.points_rows")
    con.execute("DROP VIEW main.scene_versions")
    con.execute("ALTER TABLE store.scene_versions DROP COLUMN changes")
    con.execute("UPDATE store.schema_info SET value = '1' WHERE key = 'schema_version'")
    con.execute("DELETE FROM store.schema_info WHERE key = 'vector_ranges'")
    con.close()
    lance = lancedb.connect(path / "vectors")
    for name in lance.list_tables().tables:
        table = lance.open_table(name)
        rows = table.to_arrow()
        copies = [rows.filter(pa.compute.and_(
            pa.compute.equal(rows["scene_id"], sid), pa.compute.and_(
                pa.compute.less_equal(rows["version"], v),
                pa.compute.greater(rows["to_version"], v)))) for sid, v in versions]
        copies = [c.set_column(c.schema.get_field_index("version"), "version",
                               pa.array([v] * c.num_rows, pa.int64()))
                  for c, (_, v) in zip(copies, versions)]
        full = pa.concat_tables(copies).drop_columns(["to_version"])
        schema = table.schema.remove(table.schema.get_field_index("to_version"))
        lance.drop_table(name)
        lance.create_table(name, full.cast(schema))


def test_a_schema_1_store_opens_migrated(tmp_path):
    path = tmp_path / "db"
    with herodb.open(path) as db:
        db.write_scene("house", small_house(4))
        db.write_scene("house", small_house(8))
        before = {v: _snapshot(db, "house", v) for v in (1, 2)}
    _downgrade_to_schema_1(path)
    con = duckdb.connect(str(path / "herodb.duckdb"))
    assert con.execute("SELECT count(*) FROM store.objects").fetchall()[0][0] == 8 + 12
    con.close()
    with herodb.open(path) as db:
        assert db.sql("SELECT value FROM store.schema_info WHERE key = 'schema_version'"
                      )["value"][0].as_py() == str(SCHEMA_VERSION)
        assert {v: _snapshot(db, "house", v) for v in (1, 2)} == before
        assert db.scene("house").search(vector=[1, 0, 0, 0], layer="room", k=1)[
            "node_id"][0].as_py() == 10
        # the newest copy stays open, so the next write is a delta
        objects = _stored_rows(db, "objects")
        g = small_house(8)
        g.objects[0].label = "fridge"
        assert db.write_scene("house", g) == 3
        assert _stored_rows(db, "objects") == objects + 1
        assert _snapshot(db, "house", 2) == before[2]
    with herodb.open(path) as db:      # the upgrade runs once
        assert db.vectors._space(SPACE).count_rows(f"to_version = {OPEN}") == 14


def test_two_handles_in_one_process_write_concurrently(tmp_path):
    """Issue 12 item 6: every writer told it committed has its version, vectors included,
    and every writer told it failed left nothing."""
    path = tmp_path / "db"
    handles = [herodb.open(path), herodb.open(path)]
    handles[0].write_scene("house", small_house(2))
    results: list = []

    def writer(i: int) -> None:
        g = small_house(3 + i, seed=i)
        g.stats = {"writer": i}
        try:
            results.append((i, handles[i % 2].write_scene("house", g), None))
        except Exception as exc:  # noqa: BLE001 - reported by the assertion below
            results.append((i, None, exc))

    threads = [threading.Thread(target=writer, args=(i,)) for i in range(10)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert [r for r in results if r[2] is not None] == []
    assert sorted(v for _, v, _ in results) == list(range(2, 12))
    for db in handles:
        for i, v, _ in results:
            scene = db.scene("house", v)
            assert scene.stats == {"writer": i}
            assert scene.counts()["objects"] == 4 + 3 + i
            assert len(scene.embedding_set(SPACE).node_ids) == 2 + 4 + 3 + i
    for db in handles:
        db.close()
