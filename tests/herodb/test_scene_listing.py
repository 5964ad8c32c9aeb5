"""`db.scenes()` lists stored per-version row counts (store.version_rows for full writes, the
version row's changes for updates): they equal the rows each current version really holds
after full writes, updates, deleted and compacted versions, deleted scenes; stores written
before the counts existed are backfilled on a writable open and counted per call when opened
read-only."""
from __future__ import annotations

import json

import herodb
from factories import small_house
from herodb.schema import TABLES


def _truth(db: herodb.Database) -> dict[str, tuple[int, tuple[int, ...], dict[str, int]]]:
    """What scenes() must say, read through the scene API (one table at a time)."""
    out = {}
    for name in sorted(r[0] for r in db.cursor().execute(
            "SELECT name FROM store.scenes").fetchall()):
        scene = db.scene(name)
        versions = tuple(v for (v,) in db.cursor().execute(
            "SELECT version FROM store.scene_versions v JOIN store.scenes s USING (scene_id) "
            "WHERE s.name = ? ORDER BY version", [name]).fetchall())
        out[name] = (scene.version, versions, {t: scene.table(t).num_rows for t in TABLES})
    return out


def _listed(db: herodb.Database) -> dict[str, tuple[int, tuple[int, ...], dict[str, int]]]:
    return {s.name: (s.current_version, s.versions, s.counts) for s in db.scenes()}


def _history(db: herodb.Database) -> None:
    db.write_scene("a", small_house())
    db.write_scene("b", small_house(30))
    db.write_scene("b", small_house(5))                                 # fewer objects
    db.update("a", [{"op": "remove_object", "object_id": 23}])          # one object, its node
    db.update("a", [{"op": "set_label", "object_id": 22, "label": "sofa"}])
    db.write_scene("c", small_house(12))
    db.write_scene("c", small_house(3))


def test_listed_counts_follow_writes_updates_deletes_and_compaction(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        _history(db)
        assert _listed(db) == _truth(db)
        a = _listed(db)["a"][2]
        assert a["objects"] == len(small_house().objects) - 1
        assert _listed(db)["b"][2]["objects"] == len(small_house(5).objects)
        db.delete_version("b", 2)                                      # current goes back to 1
        db.compact("a", keep=1)
        db.delete_scene("c")
        db.write_scene("d", small_house(7))                            # may reuse c's id
        assert _listed(db) == _truth(db)
        assert _listed(db)["b"][:2] == (1, (1,))
        assert _listed(db)["a"][1] == (3,)
        # b:1, d:1: one set of counts each; a:3 is an update: its counts are in its version
        # row's changes
        assert db.sql("SELECT count(*) AS n FROM store.version_rows")["n"][0].as_py() == \
            len(TABLES) * 2
        assert _listed(db)["d"][2]["objects"] == len(small_house(7).objects)
    with herodb.open(tmp_path / "db") as db:     # a new handle reads them from there
        db.update("a", [{"op": "set_movable", "object_id": 22, "movable": False}])
        db.update("a", [{"op": "remove_object", "object_id": 22}])
        assert _listed(db) == _truth(db)
        assert _listed(db)["a"][2]["objects"] == len(small_house().objects) - 2
        stored = db.sql("SELECT v.changes FROM store.scene_versions v JOIN store.scenes s ON "
                        "s.scene_id = v.scene_id AND s.current_version = v.version WHERE "
                        "s.name = 'a'")["changes"][0].as_py()
        assert json.loads(stored)["rows"] == _truth(db)["a"][2]     # stored, not counted


def test_stores_without_counts_are_backfilled_or_counted(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        _history(db)
        expected = _truth(db)
        # a store as HeroDB wrote it before version_rows existed
        db.cursor().execute("DROP TABLE store.version_rows; "
                            "DELETE FROM store.schema_info WHERE key = 'version_rows'")
    with herodb.open(tmp_path / "db", read_only=True) as ro:   # nothing written: counted
        assert _listed(ro) == expected
    with herodb.open(tmp_path / "db") as db:                   # writable: backfilled once
        assert db.sql("SELECT count(*) AS n FROM store.version_rows")["n"][0].as_py() == \
            len(TABLES) * 7                                    # every committed version
        assert _listed(db) == expected
        # a version committed by a HeroDB that does not record counts is counted
        db.write_scene("b", small_house(9))
        db.cursor().execute("DELETE FROM store.version_rows WHERE version = 3")
        assert _listed(db) == _truth(db)
        assert _listed(db)["b"][2]["objects"] == len(small_house(9).objects)
