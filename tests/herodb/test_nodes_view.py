"""The `nodes` view (one join of the layers' ranged rows with scene_versions) shows, for every
committed version, exactly the rows the per-layer definition it replaced showed; a store
written with that definition gets the new view on its first writable open."""
from __future__ import annotations

import duckdb
import pytest

import herodb
from herodb.schema import NODE_LAYERS
from tests.factories import small_house

COLUMNS = "scene_id, version, node_id, layer, label, floor_id, room_id, position"


def _per_layer_ddl() -> str:
    """The view as stores before `nodes_view` 2 defined it: one range join per layer (through
    the layer views), then the union."""
    unions = [
        f"SELECT scene_id, version, {idc} AS node_id, '{layer}' AS layer, "
        f"CAST({label} AS VARCHAR) AS label, CAST({fl} AS BIGINT) AS floor_id, "
        f"CAST({room} AS BIGINT) AS room_id, CAST({pos} AS DOUBLE[]) AS position FROM store.{tab}"
        for layer, (tab, idc, label, fl, room, pos) in NODE_LAYERS.items()]
    return ("CREATE OR REPLACE VIEW store.nodes AS " + " UNION ALL ".join(unions) + ";\n"
            "CREATE OR REPLACE VIEW main.nodes AS SELECT t.* FROM store.nodes t JOIN store.scenes "
            "s ON t.scene_id = s.scene_id AND t.version = s.current_version;")


def _rows(con, view: str) -> list[tuple]:
    return sorted(con.execute(f"SELECT {COLUMNS} FROM {view}").fetchall(), key=repr)


@pytest.fixture
def store(tmp_path):
    """Two scenes with versions that add, move, relabel and remove nodes, one version deleted
    and one scene rolled back (so ranges close, reopen and skip versions)."""
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("a", small_house(3, seed=1))
        db.update("a", [{"op": "set_label", "object_id": 21, "label": "desk"}])
        db.update("a", [{"op": "add_object", "label": "crate", "bbox_min": [1, 1, 0],
                         "bbox_max": [1.4, 1.3, 0.5]}])
        db.update("a", [{"op": "move_object", "object_id": 20, "centroid": [1.2, 2.4, 0.9]}])
        db.update("a", [{"op": "remove_object", "object_id": 100}])
        db.delete_version("a", 3)
        db.write_scene("b", small_house(0))
        db.write_scene("b", small_house(5, seed=2))
        db.update("b", [{"op": "set_label", "object_id": 22, "label": "cot"}])
    return tmp_path / "db"


def test_nodes_view_equals_the_per_layer_definition_in_every_version(store):
    con = duckdb.connect(str(store / "herodb.duckdb"))
    new, current = _rows(con, "store.nodes"), _rows(con, "main.nodes")
    versions = con.execute("SELECT scene_id, version FROM store.scene_versions WHERE "
                           "status = 'committed'").fetchall()
    con.execute(_per_layer_ddl())
    old, old_current = _rows(con, "store.nodes"), _rows(con, "main.nodes")
    assert new == old and current == old_current
    # every committed version is there, and versions differ where the updates changed them
    assert {(r[0], r[1]) for r in new} == set(versions) and len(versions) == 7
    by_version = {v: [r[2:] for r in new if (r[0], r[1]) == v] for v in versions}
    assert len(set(map(repr, by_version.values()))) == len(versions)
    con.close()


def test_a_store_with_the_per_layer_view_gets_the_new_one_when_opened_for_writing(store):
    con = duckdb.connect(str(store / "herodb.duckdb"))
    expected = _rows(con, "store.nodes")
    con.execute(_per_layer_ddl())
    con.execute("DELETE FROM store.schema_info WHERE key = 'nodes_view'")
    con.close()

    def view_sql() -> str:
        with duckdb.connect(str(store / "herodb.duckdb"), read_only=True) as c:
            return c.execute("SELECT sql FROM duckdb_views() WHERE schema_name = 'store' AND "
                             "view_name = 'nodes'").fetchall()[0][0]

    with herodb.open(store, read_only=True) as db:    # read-only: the old view stays, same rows
        assert sorted(db.cursor().execute(f"SELECT {COLUMNS} FROM store.nodes").fetchall(),
                      key=repr) == expected
    assert "store.buildings_rows" not in view_sql()
    with herodb.open(store) as db:
        assert sorted(db.cursor().execute(f"SELECT {COLUMNS} FROM store.nodes").fetchall(),
                      key=repr) == expected
        assert db.scene("a").plan_path(20, 33).reachable    # a non-nav endpoint reads the view
    assert "store.buildings_rows" in view_sql()
