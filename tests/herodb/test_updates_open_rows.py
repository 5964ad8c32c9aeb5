"""The writer's in-memory copy of a scene's open rows (herodb.neighbourhood.OpenRows), which
updates select their part from instead of reading DuckDB: after every update it must hold
exactly the open rows DuckDB holds, and any commit that does not go through it (write_scene,
another handle, compact, delete_version, a failed update) must make the next update read them
afresh."""
from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute  # noqa: F401  (pa.compute)
import pytest

import herodb
from factories import SPACE, small_house
from herodb.errors import HeroDBError, NotFound
from herodb.model import Edge, PointSet
from herodb.neighbourhood import MIRRORED, OpenRows, vector_key


def _live(rows: OpenRows, table: str) -> list[str]:
    t = rows.tables[table].filter(rows.live[table])
    return sorted(map(repr, t.to_pylist()))


def _assert_mirror_is_the_store(db, sid: int = 1, vectors: bool = False) -> None:
    """The handle's open rows (and open vector rows, which `vectors` says it must hold by
    now) equal what DuckDB and LanceDB hold."""
    rows = db._open_rows[sid]
    assert rows.generation == db.scene_commits(sid)
    fresh = OpenRows(db.cursor(), sid, 0)
    for table in MIRRORED:
        assert _live(rows, table) == _live(fresh, table), table
    assert rows.point_objects == fresh.point_objects
    assert rows.has_vectors(SPACE) or not vectors
    if rows.has_vectors(SPACE):
        fresh.add_vectors(SPACE, db.vectors.open_rows(SPACE, sid))
        assert _live(rows, vector_key(SPACE)) == _live(fresh, vector_key(SPACE))


def _random_op(rng: np.random.Generator, objects: list[int]) -> dict:
    oid = int(rng.choice(objects))
    kind = rng.choice(["set_label", "move_object", "set_movable", "set_movable_true",
                       "remove_object", "add_object", "block_nav"])
    if kind == "set_label":
        return {"op": "set_label", "object_id": oid, "label": f"thing {rng.integers(9)}"}
    if kind == "move_object":
        c = rng.uniform([0.4, 0.4, 0.2], [7.6, 2.6, 0.6])
        return {"op": "move_object", "object_id": oid, "centroid": c.tolist()}
    if kind in ("set_movable", "set_movable_true"):
        return {"op": "set_movable", "object_id": oid, "movable": kind == "set_movable_true",
                "source": "user"}
    if kind == "remove_object":
        return {"op": "remove_object", "object_id": oid}
    if kind == "add_object":
        lo = rng.uniform([0.4, 0.4, 0.0], [7.4, 2.4, 0.0])
        return {"op": "add_object", "label": "crate", "bbox_min": lo.tolist(),
                "bbox_max": (lo + [0.2, 0.2, 0.4]).tolist(), "movable": bool(rng.integers(2))}
    return {"op": "block_nav", "centre": rng.uniform([0.5, 1.3], [7.5, 1.7]).tolist(),
            "radius": 0.2}


def test_after_random_updates_the_open_rows_equal_what_the_store_reads(tmp_path):
    rng = np.random.default_rng(7)
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", small_house(n_extra_objects=25, seed=5))
        committed = 0
        for _ in range(40):
            objects = [o["object_id"] for o in db.scene("house").table("objects").to_pylist()]
            try:
                db.update("house", [_random_op(rng, objects)])
                committed += 1
            except HeroDBError:      # e.g. a disc that blocks nothing, a removed object
                continue
            _assert_mirror_is_the_store(db, vectors=committed > 10)
        assert committed >= 25
        # and a fresh handle reads the same current version as the one that wrote it
        graph = db.scene("house").graph()
    with herodb.open(tmp_path / "db") as again:
        assert again.scene("house").graph().objects == graph.objects
        assert sorted(map(repr, again.scene("house").graph().edges)) == sorted(
            map(repr, graph.edges))


def _label(db, oid: int) -> str:
    return next(o["label"] for o in db.scene("house").table("objects").to_pylist()
                if o["object_id"] == oid)


def test_a_write_scene_between_updates_is_seen_by_the_next_update(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", small_house(n_extra_objects=5))
        db.update("house", [{"op": "set_movable", "object_id": 101, "movable": False}])
        g = db.scene("house").graph()
        next(o for o in g.objects if o.id == 101).label = "written whole"
        db.write_scene("house", g)
        db.update("house", [{"op": "set_movable", "object_id": 101, "movable": True}])
        assert _label(db, 101) == "written whole"
        _assert_mirror_is_the_store(db)


def test_a_commit_by_another_handle_is_seen_by_the_next_update(tmp_path):
    with herodb.open(tmp_path / "db") as a, herodb.open(tmp_path / "db") as b:
        a.write_scene("house", small_house(n_extra_objects=5))
        a.update("house", [{"op": "set_label", "object_id": 100, "label": "by a"}])
        b.update("house", [{"op": "set_label", "object_id": 101, "label": "by b"}])
        a.update("house", [{"op": "set_label", "object_id": 102, "label": "by a again"}])
        assert [_label(a, i) for i in (100, 101, 102)] == ["by a", "by b", "by a again"]
        _assert_mirror_is_the_store(a, vectors=True)
        hits = a.scene("house").search("by b", space=SPACE, mode="text", layer="object")
        assert 101 in hits.column("node_id").to_pylist()


def test_compact_and_delete_version_are_seen_by_the_next_update(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", small_house(n_extra_objects=5))
        for i in range(3):
            db.update("house", [{"op": "set_label", "object_id": 100, "label": f"v{i + 2}"}])
        db.compact("house", keep=2)
        db.update("house", [{"op": "set_label", "object_id": 101, "label": "after compact"}])
        _assert_mirror_is_the_store(db)
        newest = db.scenes()[0].current_version
        db.delete_version("house", newest)      # current is now older than the open rows
        db.update("house", [{"op": "set_label", "object_id": 102, "label": "after delete"}])
        assert _label(db, 100) == "v4" and _label(db, 102) == "after delete"
        assert _label(db, 101) != "after compact"
        db.update("house", [{"op": "set_movable", "object_id": 102, "movable": True}])
        _assert_mirror_is_the_store(db)


def test_a_failed_update_leaves_nothing_stale(tmp_path, monkeypatch):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", small_house(n_extra_objects=5))
        label = _label(db, 101)
        db.update("house", [{"op": "set_label", "object_id": 100, "label": "first"}])
        with pytest.raises(NotFound):       # refused before anything is written
            db.update("house", [{"op": "set_label", "object_id": 101, "label": "lost"},
                                {"op": "set_movable", "object_id": 999, "movable": False}])

        def fail(*args, **kwargs):
            raise RuntimeError("disk gone")
        with monkeypatch.context() as m:    # fails inside the transaction, after the rows
            m.setattr(herodb.store.Database, "_finish", fail)
            with pytest.raises(RuntimeError):
                db.update("house", [{"op": "set_label", "object_id": 101, "label": "lost"}])
        db.update("house", [{"op": "set_movable", "object_id": 101, "movable": True}])
        assert _label(db, 101) == label
        _assert_mirror_is_the_store(db)


def test_updates_of_another_scene_keep_a_scenes_open_rows(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("a", small_house(n_extra_objects=5))
        db.write_scene("b", small_house(n_extra_objects=5))
        db.update("a", [{"op": "set_label", "object_id": 100, "label": "a1"}])
        db.update("b", [{"op": "set_label", "object_id": 100, "label": "b1"}])
        kept = db._open_rows[1]
        db.update("b", [{"op": "set_label", "object_id": 101, "label": "b2"}])
        db.update("a", [{"op": "set_label", "object_id": 101, "label": "a2"}])
        assert db._open_rows[1] is kept           # b's commits did not touch a's rows
        _assert_mirror_is_the_store(db, 1, vectors=True)
        _assert_mirror_is_the_store(db, 2, vectors=True)
        db.delete_scene("b")
        assert 2 not in db._open_rows


def test_a_space_too_large_to_keep_is_read_per_update(tmp_path, monkeypatch):
    monkeypatch.setattr(herodb.store, "_VECTOR_COPY_MAX_BYTES", 0)
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", small_house(n_extra_objects=5))
        for i, oid in enumerate((100, 101, 100)):
            db.update("house", [{"op": "set_label", "object_id": oid, "label": f"big {i}"}])
        assert not db._open_rows[1].has_vectors(SPACE)
        _assert_mirror_is_the_store(db)
        hits = db.scene("house").search("big 2", space=SPACE, mode="text", layer="object")
        assert hits.column("node_id").to_pylist()[0] == 100
        open_rows = db.vectors.open_rows(SPACE, 1, [100, 101])
        assert sorted(open_rows.column("label").to_pylist()) == ["big 1", "big 2"]


def test_closing_one_of_two_edges_of_one_key_adds_the_other_again(tmp_path):
    """Edges may repeat (src, dst, kind); rows are closed by key, so the kept one of two rows
    of a key is closed with the gone one and inserted again: the version keeps exactly it."""
    from herodb.store import _write_part_rows
    g = small_house()
    first = next(e for e in g.edges if e.kind == "nav")
    first.length = 1.0
    g.edges.append(Edge(first.src, first.dst, "nav", 1.5))
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", g)
        cur = db.cursor()
        rows = OpenRows(cur, 1, 0)
        e = rows.tables["edges"]
        pair = [(r["src"], r["dst"], r["kind"]) == (first.src, first.dst, "nav")
                for r in e.to_pylist()]
        old = rows.select("edges", pair)
        assert old.num_rows == 2
        kept = old.drop_columns(["_rid"]).filter(
            pa.compute.greater(old.column("length"), 1.0))
        deltas, patches = {}, []
        cur.execute("BEGIN TRANSACTION")
        changed = _write_part_rows(cur, "edges", 1, 2, kept, old, deltas, patches)
        open_rows = cur.execute(
            "SELECT length, from_version FROM store.edges_rows WHERE scene_id = 1 AND "
            "to_version = 2147483647 AND src = ? AND dst = ? AND kind = 'nav'",
            [first.src, first.dst]).fetchall()
        cur.execute("ROLLBACK")
        assert open_rows == [(1.5, 2)]
        assert deltas == {"edges": -1} and changed == {first.src, first.dst}
        (table, gone, added), = patches
        assert sorted(gone) == sorted(old.column("_rid").to_pylist())
        assert added.column("length").to_pylist() == [1.5]


def test_a_handle_keeps_the_open_rows_of_the_most_recently_updated_scenes_only(
        tmp_path, monkeypatch):
    monkeypatch.setattr(herodb.store, "OPEN_ROWS_SCENES", 2)
    with herodb.open(tmp_path / "db") as db:
        for name in ("a", "b", "c"):
            db.write_scene(name, small_house(n_extra_objects=3, seed=1))
        ids = {name: db.scene(name).scene_id for name in ("a", "b", "c")}
        for name in ("a", "b", "a", "c"):
            db.update(name, [{"op": "set_movable", "object_id": 23, "movable": False}])
        assert list(db._open_rows) == [ids["a"], ids["c"]]     # b, updated longest ago, went
        db.update("b", [{"op": "set_label", "object_id": 22, "label": "sofa"}])
        assert list(db._open_rows) == [ids["c"], ids["b"]]
        assert db.scene("b").table("objects").filter(
            pa.compute.equal(pa.compute.field("object_id"), 22))["label"].to_pylist() == ["sofa"]
        _assert_mirror_is_the_store(db, ids["b"])


def test_moves_and_removals_follow_the_objects_stored_points(tmp_path):
    """Only the points of objects that have some are read: they travel with a move and go
    with a removal, and the writer's list of objects with points follows."""
    g = small_house(n_extra_objects=6)
    rng = np.random.default_rng(3)
    g.points = [PointSet(oid, rng.uniform(0, 1, (20, 3)).astype(np.float32),
                         rng.integers(0, 255, (20, 3)).astype(np.uint8)) for oid in (101, 103)]
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", g)
        before = {p.node_id: p.xyz.copy() for p in db.scene("house").graph().points}
        centroid = next(o.centroid for o in g.objects if o.id == 101)
        db.update("house", [{"op": "move_object", "object_id": 101,
                             "centroid": [centroid[0] + 0.5, centroid[1], centroid[2]]}])
        db.update("house", [{"op": "move_object", "object_id": 102,
                             "centroid": [1.0, 1.0, 0.3]}])      # has no points
        _assert_mirror_is_the_store(db)
        assert db._open_rows[1].point_objects == {101, 103}
        moved = {p.node_id: p.xyz for p in db.scene("house").graph().points}
        assert np.allclose(moved[101], before[101] + np.float32([0.5, 0, 0]))
        assert np.array_equal(moved[103], before[103])
        db.update("house", [{"op": "remove_object", "object_id": 103}])
        _assert_mirror_is_the_store(db)
        assert db._open_rows[1].point_objects == {101}
        assert [p.node_id for p in db.scene("house").graph().points] == [101]
        assert [p.node_id for p in db.scene("house", 1).graph().points] == [101, 103]


def test_sweeps_join_appended_chunks_and_drop_the_dead_only_when_many(tmp_path, monkeypatch):
    """Patches append chunks; a sweep joins them (dead rows stay masked) until a quarter of
    the rows are dead, then drops those: the copy stays the store's either way."""
    import herodb.neighbourhood as nb
    monkeypatch.setattr(nb, "_MAX_CHUNKS", 3)
    kinds = []
    sweep = nb._sweep

    def counted(t, live):
        out = sweep(t, live)
        kinds.append("drop" if len(out[1]) < len(live) else "join")
        assert out[0].column(0).num_chunks <= 2 and out[0].num_rows == len(out[1])
        return out
    monkeypatch.setattr(nb, "_sweep", counted)
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", small_house(n_extra_objects=25, seed=5))
        for i in range(24):
            db.update("house", [{"op": "set_label", "object_id": 100 + i % 25,
                                 "label": f"thing {i}"}])
            _assert_mirror_is_the_store(db, vectors=True)
    assert "join" in kinds and "drop" in kinds


@pytest.mark.parametrize("n_values", [0, 1, 3, 8, 9, 40])
def test_selection_masks_match_arrows_is_in_with_nulls_and_chunks(n_values):
    """The id masks parts are selected by (`neighbourhood._in`: numpy, comparisons for a few
    ids) are Arrow's `is_in` over chunked columns with nulls: a null never matches, not even
    an id next to the ones asked for (what a null is filled with)."""
    from herodb.neighbourhood import _in
    rng = np.random.default_rng(n_values)
    chunks = [pa.array([None if rng.random() < 0.2 else int(v)
                        for v in rng.integers(-5, 60, size=int(rng.integers(0, 40)))],
                       pa.int64()) for _ in range(4)]
    column = pa.chunked_array(chunks, pa.int64())
    values = sorted({int(v) for v in rng.integers(-5, 60, size=n_values)})
    if values:          # the value below the smallest asked for is in the column, as is null
        column = pa.chunked_array([*chunks, pa.array([values[0] - 1, None], pa.int64())])
    want = pa.compute.fill_null(pa.compute.is_in(column, value_set=pa.array(values, pa.int64())),
                                False).to_numpy(zero_copy_only=False)
    got = _in(column, iter(values))
    assert got.dtype == bool and got.tolist() == want.tolist()
