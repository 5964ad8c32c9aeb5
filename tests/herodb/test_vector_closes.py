"""Deferred vector closes: a small update records the vector rows it closes in DuckDB (in
its version row) instead of rewriting them in LanceDB, every vector read excludes them,
and a fold writes them into LanceDB's `to_version`. Nothing a reader sees may depend on
whether the closes were folded: every read path is compared before and after a fold, at every
version, across scenes, after compaction, and after a writer killed between its LanceDB add
and its DuckDB commit (or in the middle of a fold, which the next open completes)."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import duckdb
import numpy as np
import pytest

import herodb
from factories import SPACE, small_house
from herodb.catalog import search_scenes
from herodb.schema import OPEN

REPO = Path(__file__).resolve().parents[2]
QUERY = [0.3, -0.2, 0.5, 0.8]


def _ops(i: int) -> list[dict]:
    """Updates that close vector rows: relabels, moves across rooms, removals and adds."""
    return [[{"op": "set_label", "object_id": 21, "label": f"sofa {i}"}],
            [{"op": "move_object", "object_id": 20, "centroid": [5.5 if i % 2 else 1.5, 2.0,
                                                                  0.4]}],
            [{"op": "set_label", "object_id": 22, "label": "lamp", "caption": f"lamp {i}"}],
            [{"op": "add_object", "label": f"crate {i}", "bbox_min": [1.0, 0.5, 0.0],
              "bbox_max": [1.2, 0.7, 0.3]}],
            [{"op": "remove_object", "object_id": 100 + i}]][i % 5]


def _reads(db: herodb.Database, name: str, version: int) -> dict:
    """Every vector read of one scene version, without the store's per-version caches (the
    rows without `to_version`: the stored range, which only a fold writes)."""
    v, sid = db.vectors, db.scene(name, version).scene_id
    pin = dict(scene_id=sid, version=version)
    matrix = v.version_matrix(SPACE, **pin)
    return {
        "rows": v.rows(SPACE, **pin).drop_columns(["to_version"]).to_pylist(),
        "search": v.search(SPACE, QUERY, k=50, **pin).to_pylist(),
        "search_object": v.search(SPACE, QUERY, k=5, layer="object", **pin).to_pylist(),
        "matrix": matrix.search(QUERY, k=50).to_pylist(),
        # BM25 scores follow LanceDB's index statistics, which move whenever LanceDB rewrites
        # a row (at each close on a store without deferral, at a fold here): the hits count
        "text": v.text_search(SPACE, "sofa lamp crate", k=50, **pin).drop_columns(
            ["score"]).to_pylist(),
        "hybrid": v.hybrid_search(SPACE, QUERY, "sofa", k=20, **pin).to_pylist(),
    }


def _pending(db: herodb.Database) -> int:
    """Deferred closes: in the version rows of unfolded versions (and the old table)."""
    return len(db._deferred_vector_closes(db.cursor()))


def _labels(db: herodb.Database, name: str, version: int) -> dict[int, str]:
    """node id -> label of the version's objects and rooms, as DuckDB holds them."""
    scene = db.scene(name, version)
    out = {r["object_id"]: r["label"] for r in scene.table("objects").to_pylist()}
    out.update({r["room_id"]: r["label"] for r in scene.table("rooms").to_pylist()})
    return out


def test_reads_are_the_same_before_and_after_a_fold(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", small_house(40))
        db.write_scene("other", small_house(10, seed=3))
        versions = [1] + [db.update("house", _ops(i)) for i in range(12)]
        assert _pending(db) > 0                # the updates deferred their closes
        before = {v: _reads(db, "house", v) for v in versions}
        live = {"house": versions[-1], "other": 1}
        ids = {n: db.scene(n).scene_id for n in live}
        cross = db.vectors.search_versions(SPACE, QUERY, {ids[n]: v for n, v in live.items()},
                                           k=60).to_pylist()
        catalogued = search_scenes(db, vector=QUERY, k=60).to_pylist()
        for v in versions:                      # each version reads its own rows, exactly
            rows = before[v]["rows"]
            assert len({r["node_id"] for r in rows}) == len(rows)
            labels = _labels(db, "house", v)
            assert {r["node_id"]: r["label"] for r in rows} == {
                n: labels[n] for n in (r["node_id"] for r in rows)}
        house = [(h["node_id"], h["label"]) for h in cross if h["scene_id"] == ids["house"]]
        assert len(house) == len({n for n, _ in house})      # no closed row comes back
        assert all(label == _labels(db, "house", versions[-1])[n] for n, label in house)

        db._fold_vector_closes()
        assert _pending(db) == 0
        table = db.vectors._space(SPACE)
        assert table.count_rows(f"to_version < {OPEN}") > 0      # the fold wrote them
        db.generation += 1          # drop the handle's cached closes, as a commit would
        for v in versions:
            assert _reads(db, "house", v) == before[v], v
        assert db.vectors.search_versions(
            SPACE, QUERY, {ids[n]: v for n, v in live.items()}, k=60).to_pylist() == cross
        assert search_scenes(db, vector=QUERY, k=60).to_pylist() == catalogued
        # a fold is idempotent
        stored = table.to_arrow().sort_by([("version", "ascending"), ("node_id", "ascending")])
        db.vectors.fold_closes(SPACE, [(ids["house"], "object", 21, 1, 2)])
        assert table.to_arrow().sort_by([("version", "ascending"),
                                         ("node_id", "ascending")]).to_pylist() == \
            stored.to_pylist()


def test_updates_after_a_fold_and_whole_graph_writes_keep_every_version(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", small_house(60))
        versions = [1] + [db.update("house", _ops(i)) for i in range(7)]
        before = {v: _reads(db, "house", v) for v in versions}
        g = db.scene("house").graph()
        g.objects[0].label = "rewritten"
        versions.append(db.write_scene("house", g))     # folds the scene's closes first
        assert _pending(db) == 0
        versions += [db.update("house", _ops(i)) for i in range(7, 40)]  # folds every 16th
        assert _pending(db) < 33
        for v, reads in before.items():
            assert _reads(db, "house", v) == reads
        for v in versions:
            rows = db.vectors.rows(SPACE, scene_id=1, version=v).to_pylist()
            assert {r["node_id"] for r in rows} == set(
                db.scene("house", v).embedding_set(SPACE).node_ids.tolist())
            assert len(rows) == len({r["node_id"] for r in rows})


def test_compact_and_delete_fold_first(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", small_house(30))
        versions = [1] + [db.update("house", _ops(i)) for i in range(9)]
        keep = {v: _reads(db, "house", v) for v in versions[-3:]}
        db.compact("house", keep=3)
        assert _pending(db) == 0
        table = db.vectors._space(SPACE)
        assert table.count_rows(f"to_version <= {versions[-3]}") == 0    # collected
        for v, reads in keep.items():
            assert _reads(db, "house", v) == reads
        db.update("house", _ops(0))
        assert _pending(db) > 0
        db.delete_scene("house")
        assert _pending(db) == 0
        assert table.count_rows() == 0


KILLED = textwrap.dedent("""
    import os, sys
    sys.path[:0] = [{repo!r}, {tests!r}]
    import herodb, herodb.store as st, herodb.vectors as hv
    if sys.argv[2] == "commit":     # the vector rows are in LanceDB, the version is not
        def finish(self, cur, *a, before_commit=None, **k):
            before_commit()
            os._exit(9)
        st.Database._finish = finish
        db = herodb.open(sys.argv[1])
        db.update("house", [{{"op": "set_label", "object_id": 21, "label": "lost"}}])
    else:                           # LanceDB has the fold (on open), DuckDB still the closes
        fold = hv.VectorIndex.fold_closes
        def fold_and_die(self, *a):
            fold(self, *a)
            os._exit(9)
        hv.VectorIndex.fold_closes = fold_and_die
        herodb.open(sys.argv[1])
""")


@pytest.mark.parametrize("where", ["commit", "fold"])
def test_a_killed_writer_leaves_every_version_as_it_was(tmp_path, where):
    path = tmp_path / "db"
    with herodb.open(path) as db:
        db.write_scene("house", small_house(30))
        versions = [1] + [db.update("house", _ops(i)) for i in range(6)]
        before = {v: _reads(db, "house", v) for v in versions}
        assert _pending(db) > 0
    code = KILLED.format(repo=str(REPO), tests=str(REPO / "tests"))
    child = subprocess.run([sys.executable, "-c", code, str(path), where], timeout=120,
                           env={**os.environ, "HF_HUB_OFFLINE": "1"})
    assert child.returncode == 9
    with herodb.open(path) as db:
        [info] = db.scenes()
        assert info.current_version == versions[-1]
        assert _pending(db) == 0                   # opening folds (again, after a killed fold)
        table = db.vectors._space(SPACE)
        assert table.count_rows(f"version > {versions[-1]}") == 0   # the lost version's rows
        assert table.count_rows(f"to_version > {versions[-1]} AND to_version < {OPEN}") == 0
        for v in versions:
            assert _reads(db, "house", v) == before[v]
        v = db.update("house", [{"op": "set_label", "object_id": 21, "label": "kept"}])
        assert {r["node_id"]: r["label"] for r in _reads(db, "house", v)["rows"]}[21] == "kept"


def _has_closes_table(path: Path) -> bool:
    con = duckdb.connect(str(path / "herodb.duckdb"), read_only=True)
    try:
        return bool(con.execute("SELECT count(*) FROM information_schema.tables WHERE "
                                "table_name = 'vector_closes'").fetchall()[0][0])
    finally:
        con.close()


def test_a_store_has_no_closes_table_and_defers_in_its_version_rows(tmp_path):
    path = tmp_path / "db"
    with herodb.open(path) as db:
        db.write_scene("house", small_house(10))
        before = _reads(db, "house", 1)
    assert not _has_closes_table(path)
    with herodb.open(path, read_only=True) as db:     # read-only: nothing deferred to read
        assert _reads(db, "house", 1) == before
    with herodb.open(path) as db:
        assert _pending(db) == 0
        v = db.update("house", _ops(0))
        assert _pending(db) == 1
        assert _reads(db, "house", 1) == before
        assert np.isin(21, db.vectors.rows(SPACE, scene_id=1, version=v)["node_id"].to_numpy())


def test_a_fold_of_more_closes_than_one_batch(tmp_path, monkeypatch):
    monkeypatch.setattr(herodb.Database, "_after_small_vector_write", lambda self: None)
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", small_house(10))
        versions = [1] + [db.update("house", [{"op": "set_label", "object_id": 100 + i % 10,
                                                "label": f"thing {i}"}]) for i in range(150)]
        assert _pending(db) == 150              # more than two LanceDB updates' worth
        before = {v: _reads(db, "house", v) for v in versions[::7] + versions[-1:]}
        db._fold_vector_closes()
        db.generation += 1
        assert _pending(db) == 0
        for v, reads in before.items():
            assert _reads(db, "house", v) == reads, v
        table = db.vectors._space(SPACE)
        assert table.count_rows(f"to_version = {OPEN}") == 16      # one open row per node


def test_closes_an_older_store_kept_in_its_table_are_read_and_folded(tmp_path):
    """Stores written before closes rode in the version rows kept them in
    `store.vector_closes`: reads exclude those too, and a fold writes and drops them."""
    path = tmp_path / "db"
    with herodb.open(path) as db:
        db.write_scene("house", small_house(20))
        versions = [1] + [db.update("house", _ops(i)) for i in range(6)]
        before = {v: _reads(db, "house", v) for v in versions}
        closes = _pending(db)
        rows = db._deferred_vector_closes(db.cursor())
    con = duckdb.connect(str(path / "herodb.duckdb"))      # as such a store holds them
    con.execute("UPDATE store.scene_versions SET changes = json_object('ops', "
                "json_extract(changes, '$.ops'), 'nodes', json_extract(changes, '$.nodes'))")
    con.execute("CREATE TABLE store.vector_closes (model_id VARCHAR NOT NULL, scene_id INTEGER "
                "NOT NULL, layer VARCHAR NOT NULL, node_id BIGINT NOT NULL, from_version "
                "INTEGER NOT NULL, to_version INTEGER NOT NULL)")
    con.executemany("INSERT INTO store.vector_closes VALUES (?, ?, ?, ?, ?, ?)", rows)
    con.close()
    with herodb.open(path, read_only=True) as db:
        assert _pending(db) == closes
        for v in versions:
            assert _reads(db, "house", v) == before[v]
    with herodb.open(path) as db:                   # a writable open folds, drops the table
        assert _pending(db) == 0
        for v in versions:
            assert _reads(db, "house", v) == before[v]
    assert not _has_closes_table(path)
