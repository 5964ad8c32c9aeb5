"""write_scene rejects bad graphs with table/row/field named, and writes nothing."""
from __future__ import annotations

import dataclasses

import numpy as np
import pyarrow as pa
import pytest

import herodb
from factories import SPACE, small_house
from herodb.errors import ValidationError
from herodb.model import EmbeddingSet, Object


@pytest.fixture
def db(tmp_path):
    with herodb.open(tmp_path / "db") as d:
        d.write_scene("house", small_house())
        yield d


def _assert_refused(db, graph, *fragments):
    before = db.sql("SELECT count(*) AS n FROM store.objects")["n"][0].as_py()
    with pytest.raises(ValidationError) as info:
        db.write_scene("house", graph)
    for f in fragments:
        assert f in str(info.value), str(info.value)
    assert db.scene("house").version == 1
    assert db.sql("SELECT count(*) AS n FROM store.objects")["n"][0].as_py() == before
    assert db.sql("SELECT count(*) AS n FROM store.scene_versions")["n"][0].as_py() == 1
    return info.value


def test_object_in_missing_room(db):
    g = small_house()
    g.objects[2].room_id = 99
    err = _assert_refused(db, g, "table objects", "row 2", "'room_id'", "room 99")
    assert (err.table, err.row, err.field) == ("objects", 2, "room_id")


def test_edge_to_missing_node(db):
    g = small_house()
    g.edges[1].dst = 12345
    _assert_refused(db, g, "table edges", "row 1", "'dst'", "12345")


def test_nan_coordinate(db):
    g = small_house()
    g.navnodes[3].y = float("nan")
    _assert_refused(db, g, "table navnodes", "row 3", "NaN")


def test_infinite_bbox(db):
    g = small_house()
    g.objects[0].bbox_max = [1.0, float("inf"), 2.0]
    _assert_refused(db, g, "table objects", "row 0", "'bbox_max'")


def test_duplicate_ids_across_layers(db):
    g = small_house()
    g.objects[1].id = 10   # a room's id
    _assert_refused(db, g, "table objects", "row 1", "duplicate node id 10", "rooms row 0")


def test_embedding_of_wrong_dimension(db):
    g = small_house()
    e = g.embeddings[0]
    g.embeddings = [EmbeddingSet(SPACE, e.node_ids, np.hstack([e.vectors, e.vectors]))]
    _assert_refused(db, g, "has dimension 4", "these vectors have 8")


def test_embedding_for_missing_node(db):
    g = small_house()
    e = g.embeddings[0]
    g.embeddings = [EmbeddingSet(SPACE, np.r_[e.node_ids[:-1], 777], e.vectors)]
    _assert_refused(db, g, "node 777 is not in the graph")


def test_non_orthonormal_pose(db):
    g = small_house()
    g.frames[0].pose = g.frames[0].pose.copy()
    g.frames[0].pose[0, 0] = 2.0
    _assert_refused(db, g, "table frames", "row 0", "'pose'", "not a rigid transform")


def test_reflection_pose(db):
    g = small_house()
    g.frames[0].pose = np.diag([1.0, 1.0, -1.0, 1.0])
    _assert_refused(db, g, "'pose'")


def test_interactive_node_needs_object(db):
    g = small_house()
    g.navnodes[-1].object_id = None
    _assert_refused(db, g, "table navnodes", "'object_id'")


def test_floor_map_shape_mismatch(db):
    g = small_house()
    g.floor_maps[0].navigable = g.floor_maps[0].navigable[:-1]
    _assert_refused(db, g, "table floor_maps", "'navigable'")


def test_contains_edges_may_not_be_given(db):
    g = small_house()
    g.edges[0].kind = "contains"
    _assert_refused(db, g, "contains edges are derived")


def test_arrow_layer_accepted_and_unknown_columns_named(tmp_path):
    with herodb.open(tmp_path / "db2") as db:
        g = small_house()
        g.objects = pa.Table.from_pylist([dataclasses.asdict(o) for o in g.objects])
        assert db.write_scene("arrow", g) == 1
        assert db.scene("arrow").graph().objects == small_house().objects
        g.objects = [dict(dataclasses.asdict(small_house().objects[0]), weight=3.0)]
        with pytest.raises(ValidationError, match=r"table objects, row 0.*unknown field.*weight"):
            db.write_scene("arrow", g)


def test_bad_scene_name(db):
    with pytest.raises(herodb.errors.InvalidArgument, match="scene name"):
        db.write_scene("  ", small_house())


def test_interacts_edge_derives_its_obstacle(tmp_path):
    g = small_house()
    for e in g.edges:
        if e.kind == "interacts":
            e.via_object = None
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", g)
        vias = db.sql("SELECT DISTINCT via_object FROM edges WHERE kind = 'interacts'")
        assert vias["via_object"].to_pylist() == [23]


def test_interacts_edge_must_touch_an_interactive_node(db):
    g = small_house()
    g.edges[0].kind = "interacts"          # 30-31, two free nodes
    _assert_refused(db, g, "table edges", "row 0", "must touch an interactive nav node")
    g = small_house()
    g.edges[-2].via_object = 20            # the refrigerator is not that node's obstacle
    _assert_refused(db, g, "'via_object'", "not the obstacle")
