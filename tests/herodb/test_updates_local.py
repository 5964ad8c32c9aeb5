"""The touched-rows-only update path (herodb/neighbourhood.py) against the whole-graph one, and
block_nav / unblock_nav on disc regions.

Every batch is applied twice: by `db.update` (loads only the part of the version the ops can
read or change) and by applying the same ops to the whole current graph and writing it with
`write_scene` (a rebuild of the changed world). The current versions must be equal row for row,
vectors and params included. The small house: corridor y = 1.5, door at x = 4, carton 23 in it
with interactive node 50 joined to waypoints 33 (3.0, 1.5) and 34 (5.0, 1.5)."""
from __future__ import annotations

import numpy as np
import pytest

import herodb
from factories import SPACE, small_house
from herodb.errors import FailedPrecondition, InvalidArgument, NotFound
from herodb.model import Edge, NavNode
from herodb.schema import TABLES
from herodb.updates import apply_ops, parse_ops, reembed

DOOR = {"centre": [4.0, 1.5], "radius": 0.4}


def _world():
    """The house with 30 more objects, two object-object adjacencies and a long nav edge 60-61
    down the corridor, whose ends lie beyond the reach of an obstacle put in its middle."""
    g = small_house(n_extra_objects=30, seed=3)
    g.navnodes += [NavNode(60, 2, 0.3, 1.55, 0.0, room_id=10),
                   NavNode(61, 2, 7.7, 1.55, 0.0, room_id=11)]
    g.edges.append(Edge(60, 61, "nav", 7.4))
    g.edges += [Edge(20, 21, "adjacent"), Edge(102, 103, "adjacent")]   # as a DSG import has
    return g


def _snapshot(scene) -> dict:
    out = {t: sorted(map(repr, scene.table(t).to_pylist())) for t in TABLES}
    es = scene.embedding_set(SPACE)
    order = np.argsort(es.node_ids)
    out["vectors"] = (es.node_ids[order].tolist(), es.vectors[order].tobytes())
    out["params"] = scene.params
    return out


def _whole_graph_update(db, ops) -> None:
    scene = db.scene("house")
    graph = scene.graph()
    world = apply_ops(graph, graph.params, parse_ops(ops))
    reembed(world)
    db.write_scene("house", world.g)


def _new_object(scene, label: str) -> int:
    return max(o["object_id"] for o in scene.table("objects").to_pylist()
               if o["label"] == label)


BATCHES = [
    lambda s: [{"op": "set_label", "object_id": 22, "label": "sofa", "caption": "green"}],
    lambda s: [{"op": "add_object", "label": "stool", "bbox_min": [4.3, 1.45, 0.0],
                "bbox_max": [4.5, 1.65, 0.5]}],
    lambda s: [{"op": "move_object", "object_id": 21, "centroid": [6.0, 0.8, 0.4]}],
    lambda s: [{"op": "set_movable", "object_id": 23, "movable": False}],
    lambda s: [{"op": "set_movable", "object_id": 23, "movable": True, "source": "verifier"}],
    lambda s: [{"op": "add_object", "label": "chair", "bbox_min": [5.8, 1.3, 0.0],
                "bbox_max": [6.2, 1.7, 0.9]}],
    lambda s: [{"op": "set_movable", "object_id": _new_object(s, "chair"), "movable": True}],
    lambda s: [{"op": "move_object", "object_id": 23, "centroid": [2.0, 1.5, 0.25]}],
    lambda s: [{"op": "remove_object", "object_id": 20},
               {"op": "set_label", "object_id": 101, "caption": "a red box"},
               {"op": "move_object", "object_id": 102, "bbox_min": [0.5, 0.5, 0.0],
                "bbox_max": [0.9, 0.9, 0.4]}],
    lambda s: [{"op": "block_nav", "centre": [6.0, 1.5, 0.0], "radius": 0.3}],
    lambda s: [{"op": "add_object", "label": "crate", "bbox_min": [6.5, 0.3, 0.0],
                "bbox_max": [7.0, 0.8, 0.5], "movable": True},
               {"op": "remove_object", "object_id": _new_object(s, "chair")}],
    lambda s: [{"op": "unblock_nav", "centre": [6.0, 1.5], "radius": 0.5}],
    lambda s: [{"op": "block_nav", "src": 36, "dst": 37},
               {"op": "move_object", "object_id": 103, "centroid": [3.0, 1.5, 0.3]},
               {"op": "remove_object", "object_id": 104}],
    lambda s: [{"op": "move_object", "object_id": 23, "centroid": [4.0, 1.5, 0.25]},
               {"op": "set_movable", "object_id": 23, "movable": True,
                "source": "interaction"}],
]


def test_local_updates_equal_the_whole_graph_path(tmp_path):
    with herodb.open(tmp_path / "local") as local, herodb.open(tmp_path / "whole") as whole:
        for db in (local, whole):
            db.write_scene("house", _world())
        history = {1: _snapshot(local.scene("house"))}
        assert frozenset((60, 61)) in _nav_edges(local.scene("house"))
        for i, batch in enumerate(BATCHES):
            ops = batch(local.scene("house"))
            version = local.update("house", ops)
            _whole_graph_update(whole, ops)
            got, want = _snapshot(local.scene("house")), _snapshot(whole.scene("house"))
            for key in want:
                assert got[key] == want[key], f"batch {i} ({ops}): {key} differ"
            history[version] = got
            assert local.scenes()[0].counts == whole.scenes()[0].counts     # stored counts
            if i == 1:      # the stool cut the long edge far from both its ends
                assert frozenset((60, 61)) not in _nav_edges(local.scene("house"))
        # every older version still reads exactly as it was committed
        for version, snap in history.items():
            assert _snapshot(local.scene("house", version)) == snap


def test_one_object_update_stores_only_its_rows(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", small_house(n_extra_objects=30))
        count = {t: db.sql(f"SELECT count(*) AS n FROM store.{t}_rows")["n"][0].as_py()
                 for t in TABLES}
        db.update("house", [{"op": "set_movable", "object_id": 22, "movable": False,
                             "source": "user"}])
        grown = {t: db.sql(f"SELECT count(*) AS n FROM store.{t}_rows")["n"][0].as_py()
                 - count[t] for t in TABLES}
        assert grown == {t: int(t == "objects") for t in TABLES}
        assert db.changes("house", 1)[0]["nodes"] == [22]


@pytest.fixture
def db(tmp_path):
    with herodb.open(tmp_path / "db") as d:
        d.write_scene("house", small_house())
        yield d


def _nav_edges(scene) -> set[frozenset]:
    return {frozenset((r["src"], r["dst"])) for r in scene.table("edges").to_pylist()
            if r["kind"] in ("nav", "interacts")}


def test_block_a_disc_then_unblock_restores_the_version(db):
    first = db.scene("house")
    db.update("house", [{"op": "block_nav", **DOOR}])
    blocked = db.scene("house")
    assert _nav_edges(first) - _nav_edges(blocked) == {frozenset((33, 50)),
                                                       frozenset((50, 34))}
    assert not blocked.plan_path(30, 37).reachable
    fm, res = blocked.floor_map(2), 0.05
    assert not fm.navigable[int(1.5 / res), int(4.0 / res)]           # the disc's centre
    assert not fm.navigable[int(1.5 / res), int(3.7 / res)]           # 0.3 m from it
    assert fm.navigable[int(1.5 / res), int(3.5 / res)]               # 0.5 m away: outside
    # the change feed names the floor (its map) and the ends of the dropped edges
    assert db.changes("house", 1)[0]["nodes"] == [2, 33, 34, 50]
    [region] = blocked.params["blocked_regions"]
    assert region["floor_id"] == 2 and len(region["edges"]) == 2
    db.update("house", [{"op": "unblock_nav", **DOOR}])
    again = db.scene("house")
    assert _nav_edges(again) == _nav_edges(first)
    assert np.array_equal(again.floor_map(2).navigable, first.floor_map(2).navigable)
    assert "blocked_regions" not in again.params
    assert again.plan_path(30, 37).reachable
    assert _nav_edges(db.scene("house", 2)) == _nav_edges(blocked)     # v2 unchanged


def test_overlapping_blocks_and_a_footprint_inside_one(db):
    first = db.scene("house")
    db.update("house", [{"op": "block_nav", "centre": [5.4, 1.5], "radius": 0.3},
                        {"op": "block_nav", "centre": [5.7, 1.5], "radius": 0.3}])
    # edge 34-35 (5.0 -> 5.5) crosses both discs; the first block dropped it
    db.update("house", [{"op": "unblock_nav", "centre": [5.4, 1.5], "radius": 0.01}])
    half = db.scene("house")
    assert frozenset((34, 35)) not in _nav_edges(half)          # the second still lies across
    [left] = half.params["blocked_regions"]
    assert left["centre"] == [5.7, 1.5] and [34, 35] == left["edges"][0][:2]
    # an object put inside the remaining block and removed again changes nothing it returns
    db.update("house", [{"op": "add_object", "label": "box", "bbox_min": [5.6, 1.4, 0.0],
                         "bbox_max": [5.8, 1.6, 0.3]}])
    box = max(o["object_id"] for o in db.scene("house").table("objects").to_pylist())
    db.update("house", [{"op": "remove_object", "object_id": box}])
    db.update("house", [{"op": "unblock_nav", "centre": [5.7, 1.5], "radius": 0.01}])
    last = db.scene("house")
    assert _nav_edges(last) == _nav_edges(first)
    fm0, fm = first.floor_map(2), last.floor_map(2)
    # everything comes back except where the freed footprint's rule is conservative: cells
    # within the robot radius of an occupied cell (none here) stay as the ingest left them
    assert np.array_equal(fm.navigable, fm0.navigable)
    assert last.plan_path(30, 37).reachable


def test_disc_ops_are_checked_and_write_nothing_on_failure(db):
    bad = [
        ({"op": "block_nav", "centre": [4.0, 1.5]}, InvalidArgument, r"ops\[0\]\.radius"),
        ({"op": "block_nav", "centre": [4.0], "radius": 1}, InvalidArgument,
         r"ops\[0\]\.centre"),
        ({"op": "block_nav", "centre": [4.0, 1.5], "radius": -1}, InvalidArgument,
         r"ops\[0\]\.radius"),
        ({"op": "block_nav", "src": 33, "centre": [4.0, 1.5], "radius": 1}, InvalidArgument,
         r"ops\[0\]\.centre"),
        ({"op": "block_nav", "src": 33}, InvalidArgument, r"ops\[0\]\.dst"),
        ({"op": "unblock_nav"}, InvalidArgument, r"ops\[0\]\.src"),
        ({"op": "block_nav", "centre": [4.0, 1.5, 9.0], "radius": 1}, InvalidArgument,
         r"ops\[0\]\.floor_id"),
        # found when applied: after a good op, so nothing of that one is written either
        ({"op": "block_nav", "centre": [4.0, 1.5], "radius": 1, "floor_id": 7}, NotFound,
         r"ops\[1\]\.floor_id"),
        ({"op": "unblock_nav", **DOOR}, NotFound, r"ops\[1\]\.centre"),
        ({"op": "block_nav", "centre": [50.0, 50.0], "radius": 0.5}, FailedPrecondition,
         r"ops\[1\].*blocks no nav edge"),
    ]
    for op, error, where in bad:
        with pytest.raises(error, match=where):
            db.update("house", [op] if error is InvalidArgument else
                      [{"op": "set_label", "object_id": 21, "label": "x"}, op])
    assert db.scenes()[0].versions == (1,)


def test_disc_block_on_a_connectivity_graph_scene(tmp_path):
    world = small_house()
    world.floor_maps = []
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("graph", world)
        first = db.scene("graph")
        db.update("graph", [{"op": "block_nav", "centre": [6.0, 1.5], "radius": 0.2}])
        blocked = db.scene("graph")
        # by geometry alone: the one edge whose segment passes within 0.2 m of (6.0, 1.5)
        assert _nav_edges(first) - _nav_edges(blocked) == {frozenset((35, 36))}
        assert not blocked.plan_path(34, 37).reachable
        db.update("graph", [{"op": "unblock_nav", "centre": [6.0, 1.5], "radius": 0.2}])
        assert _nav_edges(db.scene("graph")) == _nav_edges(first)
        assert db.scene("graph").plan_path(34, 37).reachable


def test_an_update_that_leaves_navigation_alone_keeps_the_nav_graph(db):
    graph = db.scene("house").nav_graph()
    v2 = db.update("house", [{"op": "set_label", "object_id": 22, "caption": "a big bed"},
                             {"op": "set_movable", "object_id": 21, "movable": False}])
    assert db.scene("house", v2).nav_graph() is graph        # carried over, not rebuilt
    v3 = db.scene("house").report_interaction(23, succeeded=False)
    fresh = db.scene("house", v3).nav_graph()
    assert fresh is not graph and 50 not in fresh.ids.tolist()
    assert not db.scene("house", v3).plan_path(33, 34).reachable


def test_a_new_movability_score_reprices_the_interactive_node(db):
    """The planner prices a node at cost / P(movable): a version whose movable object's score
    changed must not inherit the old version's nav graph."""
    graph = db.scene("house").nav_graph()
    node = int(np.flatnonzero(graph.object_id == 23)[0])
    v2 = db.update("house", [{"op": "set_movable", "object_id": 23, "movable": True,
                              "score": 0.25}])
    fresh = db.scene("house", v2).nav_graph()
    assert fresh is not graph
    assert fresh.movability[int(np.flatnonzero(fresh.object_id == 23)[0])] == 0.25
    assert graph.movability[node] != 0.25


def _ingest_like_house():
    """The house with a floor map built as the ingest builds one: the structure's cells
    (`static`) are the walls dilated by the robot radius, occupancy is static or object,
    navigable is known and off the structure and not within the robot radius of an object."""
    from scipy import ndimage
    from skimage.morphology import disk

    from herodb.updates import ROBOT_RADIUS
    g = small_house()
    fm = g.floor_maps[0]
    robot = disk(max(1, round(ROBOT_RADIUS / fm.resolution))).astype(bool)
    walls = fm.occupancy == 1
    static = ndimage.binary_dilation(walls, robot)
    h, w = walls.shape
    xs, ys = (np.arange(w) + 0.5) * fm.resolution, (np.arange(h) + 0.5) * fm.resolution
    objects = np.zeros_like(walls)
    for o in g.objects:
        objects |= (((ys >= o.bbox_min[1]) & (ys <= o.bbox_max[1]))[:, None]
                    & ((xs >= o.bbox_min[0]) & (xs <= o.bbox_max[0]))[None, :])
    fm.occupancy = np.where(static | objects, 1, 0).astype(np.uint8)
    fm.navigable = ~static & ~ndimage.binary_dilation(objects, robot)
    fm.static = static
    return g


def test_a_box_against_a_wall_added_and_removed_gives_back_every_navigable_cell(tmp_path):
    """Freeing a footprint restores what a re-ingest of the world without the box has: the
    structure's cells stay blocked, the cells the box blocked become navigable again, none
    lost along the wall (the wall band is not dilated a second time)."""
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", _ingest_like_house())
        before = db.scene("house").floor_map(2)
        assert before.static is not None and before.static.any()
        v = db.update("house", [{"op": "add_object", "label": "box", "bbox_min": [1.0, 0.05, 0.0],
                                 "bbox_max": [1.6, 0.6, 0.5]}])
        added = db.scene("house").floor_map(2)
        assert added.navigable.sum() < before.navigable.sum()
        box = _new_object(db.scene("house"), "box")
        db.update("house", [{"op": "remove_object", "object_id": box}], expected_version=v)
        after = db.scene("house").floor_map(2)
        assert after.navigable.sum() == before.navigable.sum()
        assert np.array_equal(after.navigable, before.navigable)
        assert np.array_equal(after.occupancy, before.occupancy)
        assert np.array_equal(after.static, before.static)


def test_a_floor_map_without_a_static_layer_keeps_the_conservative_rule(tmp_path):
    """Maps written before schema 4 (static unknown): freeing makes navigable only what no
    occupied cell blocks, so nothing next to a wall becomes navigable that was not."""
    g = _ingest_like_house()
    g.floor_maps[0].static = None
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", g)
        before = db.scene("house").floor_map(2)
        assert before.static is None
        db.update("house", [{"op": "add_object", "label": "box", "bbox_min": [1.0, 0.05, 0.0],
                             "bbox_max": [1.6, 0.6, 0.5]}])
        box = _new_object(db.scene("house"), "box")
        db.update("house", [{"op": "remove_object", "object_id": box}])
        after = db.scene("house").floor_map(2)
        assert not (after.navigable & ~before.navigable).any()
        assert after.navigable.sum() < before.navigable.sum()


def test_the_static_layer_travels_through_bundles_and_old_stores_open(tmp_path):
    with herodb.open(tmp_path / "a") as db:
        db.write_scene("house", _ingest_like_house())
        static = db.scene("house").floor_map(2).static
        db.export_scene("house", tmp_path / "bundle")
    with herodb.open(tmp_path / "b") as db:
        db.import_scene(tmp_path / "bundle")
        assert np.array_equal(db.scene("house").floor_map(2).static, static)
        db.export_scene("house", tmp_path / "again")
    for f in sorted((tmp_path / "bundle" / "tables").iterdir()):
        assert f.read_bytes() == (tmp_path / "again" / "tables" / f.name).read_bytes(), f.name
    # a schema-3 store (floor maps without the column) opens migrated, its maps' static unknown
    import duckdb
    con = duckdb.connect(str(tmp_path / "a" / "herodb.duckdb"))
    con.execute("ALTER TABLE store.floor_maps_rows DROP COLUMN static; UPDATE store.schema_info "
                "SET value = '3' WHERE key = 'schema_version'")
    con.close()
    with herodb.open(tmp_path / "a") as db:
        assert db.scene("house").floor_map(2).static is None
        assert db.sql("SELECT value FROM store.schema_info WHERE key = 'schema_version'"
                      ).column(0).to_pylist() == ["4"]
        assert db.update("house", [{"op": "move_object", "object_id": 21,
                                    "centroid": [6.0, 0.8, 0.4]}]) == 2


def _next_node_id(scene) -> int:
    """The id the next node added to this version gets (what a client guesses)."""
    ids = [0]
    for table, column in (("buildings", "building_id"), ("floors", "floor_id"),
                          ("rooms", "room_id"), ("objects", "object_id"),
                          ("navnodes", "navnode_id"), ("frames", "frame_id")):
        ids += scene.table(table).column(column).to_pylist()
    return max(ids) + 1


@pytest.mark.parametrize("move", [
    {"centroid": [2.0, 1.55, 0.25]},
    {"bbox_min": [1.8, 1.4, 0.0], "bbox_max": [2.2, 1.7, 0.5]},
])
def test_an_object_added_and_moved_in_one_batch_cuts_the_edges_at_its_new_place(tmp_path, move):
    """The object is added far from the long corridor edge 60-61 and moved onto it in the same
    batch (the client names it by the id it will get): the edge is cut, as on the whole graph."""
    with herodb.open(tmp_path / "local") as local, herodb.open(tmp_path / "whole") as whole:
        for db in (local, whole):
            db.write_scene("house", _world())
        new = _next_node_id(local.scene("house"))
        ops = [{"op": "add_object", "label": "crate", "bbox_min": [4.4, 0.15, 0.0],
                "bbox_max": [4.8, 0.45, 0.5]},
               {"op": "move_object", "object_id": new, **move},
               {"op": "set_movable", "object_id": new, "movable": True}]
        local.update("house", ops)
        _whole_graph_update(whole, ops)
        assert frozenset((60, 61)) not in _nav_edges(whole.scene("house"))
        got, want = _snapshot(local.scene("house")), _snapshot(whole.scene("house"))
        for key in want:
            assert got[key] == want[key], f"{key} differ"
