"""Typed updates on the small house (hand-checked geometry: corridor y = 1.5, the door at
x = 4, the carton 23 in it with interactive node 50 joined to waypoints 33 and 34) and on the
same house without floor maps (a connectivity-graph scene)."""
from __future__ import annotations

import numpy as np
import pytest

import herodb
from factories import SPACE, small_house
from herodb.errors import Aborted, FailedPrecondition, InvalidArgument, NotFound
from herodb.schema import TABLES


@pytest.fixture
def db(tmp_path):
    with herodb.open(tmp_path / "db") as d:
        d.write_scene("house", small_house())
        yield d


def _rows(scene, table, key):
    return {r[key]: r for r in scene.table(table).to_pylist()}


def _edges(scene, kind):
    return sorted((r["src"], r["dst"]) for r in scene.table("edges").to_pylist()
                  if r["kind"] == kind)


def _snapshot(scene):
    return {t: scene.table(t).to_pylist() for t in TABLES}


def test_bad_ops_name_index_and_field_and_write_nothing(db):
    bad = [
        ([{"op": "set_movable", "object_id": 23, "movable": False},
          {"op": "move_object", "object_id": 23, "centroid": [1, 2]}],
         InvalidArgument, r"ops\[1\]\.centroid"),
        ([{"op": "teleport", "object_id": 23}], InvalidArgument, r"ops\[0\]\.op"),
        ([{"op": "set_movable", "object_id": 23}], InvalidArgument, r"ops\[0\]\.movable"),
        ([{"op": "set_movable", "object_id": 23, "movable": "no"}], InvalidArgument,
         r"ops\[0\]\.movable"),
        ([{"op": "set_label", "object_id": 23, "colour": "red"}], InvalidArgument,
         r"ops\[0\]\.colour"),
        ([{"op": "add_object", "label": "box", "bbox_min": [1, 1, 0], "bbox_max": [0, 2, 1]}],
         InvalidArgument, r"ops\[0\]\.bbox_max"),
        ([{"op": "set_label", "object_id": 23, "label": "x"},
          {"op": "remove_object", "object_id": 999}], NotFound, r"ops\[1\]\.object_id"),
        ([], InvalidArgument, "ops"),
    ]
    for ops, error, where in bad:
        with pytest.raises(error, match=where):
            db.update("house", ops)
    assert db.scenes()[0].versions == (1,)


def test_stale_expected_version_is_aborted(db):
    assert db.update("house", [{"op": "set_label", "object_id": 21, "label": "desk"}],
                     expected_version=1) == 2
    with pytest.raises(Aborted, match="version 2"):
        db.update("house", [{"op": "set_label", "object_id": 21, "label": "bench"}],
                  expected_version=1)
    assert db.scenes()[0].versions == (1, 2)


def test_failed_push_makes_the_obstacle_impassable_on_the_next_plan(db):
    before = db.scene("house")
    old = _snapshot(before)
    assert before.plan_path(33, 34).interactions[0].object_id == 23
    v = before.report_interaction(23, succeeded=False)
    now = db.scene("house")
    assert now.version == v == 2
    carton = _rows(now, "objects", "object_id")[23]
    assert (carton["movable"], carton["movability_source"], carton["interaction_cost"]) == (
        False, "interaction", None)
    assert 50 not in _rows(now, "navnodes", "navnode_id")
    assert _edges(now, "interacts") == []
    assert not now.plan_path(33, 34).reachable        # the door is shut by a fixed carton
    assert _snapshot(db.scene("house", 1)) == old      # version 1 unchanged
    assert db.scene("house", 1).plan_path(33, 34).reachable
    # a later successful push restores a joined interactive node (the ingest's joining rule
    # joins the two waypoints either side of the door, as the hand-made graph did)
    db.scene("house").report_interaction(23, succeeded=True)
    again = db.scene("house")
    [node] = [n for n in again.table("navnodes").to_pylist() if n["object_id"] == 23]
    assert sorted(b for a, b in _edges(again, "interacts")) == [33, 34]
    assert _rows(again, "objects", "object_id")[23]["movability_source"] == "interaction"
    path = again.plan_path(33, 34)
    assert path.reachable and path.node_ids == [33, node["navnode_id"], 34]


def test_move_object_matches_a_rebuild_of_the_moved_world(db):
    db.update("house", [{"op": "move_object", "object_id": 21, "centroid": [6.0, 0.8, 0.4]}])
    moved = db.scene("house")
    world = small_house()
    table = next(o for o in world.objects if o.id == 21)
    shift = np.array([6.0, 0.8, 0.4]) - table.centroid    # the bbox moves with the centroid
    table.centroid = [6.0, 0.8, 0.4]
    table.bbox_min = (np.array(table.bbox_min) + shift).tolist()   # 5.5, 0.3, 0.0
    table.bbox_max = (np.array(table.bbox_max) + shift).tolist()   # 6.5, 1.3, 0.8
    table.room_id = 11                                  # now in the bedroom
    with herodb.open(db.path.parent / "rebuild") as other:
        other.write_scene("house", world)
        rebuilt = other.scene("house")
        for t in ("objects", "rooms", "navnodes"):
            assert _rows(moved, t, t[:-1] + "_id" if t != "navnodes" else "navnode_id") == \
                _rows(rebuilt, t, t[:-1] + "_id" if t != "navnodes" else "navnode_id")
        assert _edges(moved, "contains") == _edges(rebuilt, "contains")
    fm_old, fm = db.scene("house", 1).floor_map(2), moved.floor_map(2)
    res = fm.resolution
    # old footprint x 1.5..2.5, y 1.0..2.0 freed; new one occupied (cells by their centres)
    assert fm.occupancy[int(1.5 / res), int(2.0 / res)] == 0
    assert fm.occupancy[int(0.8 / res), int(6.0 / res)] == 1
    assert fm_old.occupancy[int(0.8 / res), int(6.0 / res)] == 0
    assert not fm.navigable[int(0.8 / res), int(6.0 / res)]
    # the factory's map has walls only, so just the new 1 m x 1 m footprint changed
    assert (fm.occupancy != fm_old.occupancy).sum() == 20 * 20


def test_an_added_obstacle_blocks_the_corridor_and_joins_if_movable(db):
    corridor = {"op": "add_object", "label": "chair", "bbox_min": [5.8, 1.3, 0.0],
                "bbox_max": [6.2, 1.7, 0.9]}
    db.update("house", [corridor])
    fixed = db.scene("house")
    [chair] = [o for o in fixed.table("objects").to_pylist() if o["label"] == "chair"]
    assert chair["room_id"] == 11 and chair["floor_id"] == 2
    assert (35, 36) not in _edges(fixed, "nav")        # 5.5 -> 6.5 runs through the chair
    assert (34, 35) in _edges(fixed, "nav") and (36, 37) in _edges(fixed, "nav")
    assert not fixed.plan_path(34, 37).reachable
    db.update("house", [{"op": "set_movable", "object_id": chair["object_id"],
                         "movable": True, "source": "verifier", "score": 0.8}])
    movable = db.scene("house")
    [node] = [n for n in movable.table("navnodes").to_pylist()
              if n["object_id"] == chair["object_id"]]
    assert sorted(b for a, b in _edges(movable, "interacts") if a == node["navnode_id"]) == [
        35, 36]
    path = movable.plan_path(34, 37)
    assert path.reachable and [i.object_id for i in path.interactions] == [chair["object_id"]]


def test_remove_object_drops_its_node_edges_and_vector(db):
    db.update("house", [{"op": "remove_object", "object_id": 23}])
    now = db.scene("house")
    assert 23 not in _rows(now, "objects", "object_id")
    assert 50 not in _rows(now, "navnodes", "navnode_id")
    assert all(23 not in (a, b) for a, b in _edges(now, "contains"))
    assert 23 not in now.embedding_set(SPACE).node_ids.tolist()
    assert 23 in db.scene("house", 1).embedding_set(SPACE).node_ids.tolist()
    fm = now.floor_map(2)
    assert fm.occupancy[int(1.5 / 0.05), int(3.8 / 0.05)] == 0


def test_set_label_updates_text_search_and_stores_one_object_row(db):
    objects = db.sql("SELECT count(*) AS n FROM store.objects_rows")["n"][0].as_py()
    db.update("house", [{"op": "set_label", "object_id": 22, "label": "sofa",
                         "caption": "a green sofa"}])
    assert db.sql("SELECT count(*) AS n FROM store.objects_rows")["n"][0].as_py() == objects + 1
    hits = db.scene("house").search("sofa", mode="text", k=3)
    assert hits["node_id"].to_pylist()[:1] == [22]
    assert db.scene("house", 1).search("sofa", mode="text", k=3).num_rows == 0
    # the client-supplied vector is kept as it was
    v1, v2 = (db.scene("house", v).embedding_set(SPACE) for v in (1, 2))
    assert np.array_equal(v1.vectors[v1.node_ids == 22], v2.vectors[v2.node_ids == 22])


def test_block_and_unblock_a_nav_edge(db):
    db.update("house", [{"op": "block_nav", "src": 35, "dst": 34}])
    assert (34, 35) not in _edges(db.scene("house"), "nav")
    assert not db.scene("house").plan_path(34, 37).reachable
    db.update("house", [{"op": "unblock_nav", "src": 34, "dst": 35}])
    assert (34, 35) in _edges(db.scene("house"), "nav")
    assert db.scene("house").plan_path(34, 37).reachable
    with pytest.raises(NotFound, match=r"ops\[0\]"):
        db.update("house", [{"op": "block_nav", "src": 30, "dst": 37}])


def test_connectivity_graph_scene_takes_what_needs_no_floor_map(tmp_path):
    world = small_house()
    world.floor_maps = []
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("graph", world)
        db.update("graph", [{"op": "move_object", "object_id": 21, "centroid": [6.0, 1.0, 0.4]},
                            {"op": "set_movable", "object_id": 23, "movable": False}])
        now = db.scene("graph")
        assert _rows(now, "objects", "object_id")[21]["room_id"] == 11
        assert 50 not in _rows(now, "navnodes", "navnode_id")
        with pytest.raises(FailedPrecondition, match=r"ops\[0\].*floor map"):
            db.update("graph", [{"op": "set_movable", "object_id": 22, "movable": True}])
        assert db.scenes()[0].versions == (1, 2)


def test_hql_writes_compile_to_the_same_ops(db):
    with pytest.raises(herodb.errors.PermissionDenied, match="write=True"):
        db.query("MATCH (o:Object {id: 23}) SET o.movable = false")
    assert db.scenes()[0].versions == (1,)
    assert db.query("MATCH (o:Object {id: 23}) SET o.movable = false", write=True) == 2
    carton = _rows(db.scene("house"), "objects", "object_id")[23]
    assert (carton["movable"], carton["movability_source"]) == (False, "user")
    v = db.query("USE SCENE 'house' MATCH (o:Object {id: $id}) SET o.label = 'desk', "
                 "o.centroid = [6.0, 0.8, 0.4]", {"id": 21}, write=True)
    desk = _rows(db.scene("house", v), "objects", "object_id")[21]
    assert (desk["label"], desk["room_id"], desk["centroid"]) == ("desk", 11, [6.0, 0.8, 0.4])
    assert db.query("MATCH (o:Object {id: 20}) DELETE o", write=True) == 4
    assert 20 not in _rows(db.scene("house"), "objects", "object_id")
    v = db.query("CREATE (o:Object {label: 'chair', bbox_min: [5.8, 1.3, 0.0], "
                 "bbox_max: [6.2, 1.7, 0.9]})", write=True)
    assert [o["room_id"] for o in db.scene("house", v).table("objects").to_pylist()
            if o["label"] == "chair"] == [11]
    # a read that merely mentions a keyword in a string is a read
    got = db.query("MATCH (o:Object) WHERE o.label = 'SET' RETURN count(*) AS n")
    assert got["n"].to_pylist() == [0]
    with pytest.raises(InvalidArgument, match="write clause"):
        db.query("MATCH (o:Object) RETURN count(*)", write=True)
    with pytest.raises(herodb.errors.QueryError, match="settable"):
        db.query("MATCH (o:Object {id: 21}) SET o.n_points = 3", write=True)
    with pytest.raises(InvalidArgument, match=r"ops\[0\]\.movable"):
        db.query("MATCH (o:Object {id: 21}) SET o.movable = 'yes'", write=True)
