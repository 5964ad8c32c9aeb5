"""A writer killed with SIGKILL in the middle of a large write leaves the previous version
intact, queryable and identical, and no trace of the partial one after reopening."""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pyarrow as pa
import pytest

import herodb
from factories import SPACE, small_house
from herodb.schema import TABLES

REPO = Path(__file__).resolve().parents[2]

# The child writes a large version; the hook stops it inside the DuckDB transaction, after the
# vector rows and some tables are in, so the kill lands exactly mid-commit.
HOOKED_WRITER = textwrap.dedent("""
    import sys, time
    sys.path[:0] = [{repo!r}, {tests!r}]
    import herodb, herodb.store as st
    from factories import small_house

    class Proxy:
        def __init__(self, cur): self.cur = cur
        def __getattr__(self, name): return getattr(self.cur, name)
        def execute(self, q, *a):
            r = self.cur.execute(q, *a)
            if q.startswith("INSERT INTO store.edges"):
                print("MID-COMMIT", flush=True)
                time.sleep(120)
            return r

    original = st.Database._write_rows
    st.Database._write_rows = lambda self, cur, *a: original(self, Proxy(cur), *a)
    db = herodb.open(sys.argv[1])
    db.write_scene("house", small_house(20000, seed=1))
""")

# The child writes ever larger versions until killed at a random moment.
LOOPING_WRITER = textwrap.dedent("""
    import sys
    sys.path[:0] = [{repo!r}, {tests!r}]
    import herodb
    from factories import small_house
    db = herodb.open(sys.argv[1])
    print("OPEN", flush=True)
    for i in range(1000):
        g = small_house(5000 + 100 * i, seed=i)
        g.stats = {{"n_objects": len(g.objects), "n_vectors": len(g.embeddings[0].node_ids)}}
        db.write_scene("house", g)
""")


def _snapshot(db: herodb.Database, version: int) -> dict[str, list]:
    scene = db.scene("house", version)
    snap = {t: scene.table(t).to_pylist() for t in TABLES}
    snap["vectors"] = sorted(scene.embedding_set(SPACE).node_ids.tolist())
    return snap


def _child(script: str, db_path: Path) -> subprocess.Popen:
    code = script.format(repo=str(REPO), tests=str(REPO / "tests"))
    return subprocess.Popen([sys.executable, "-c", code, str(db_path)], stdout=subprocess.PIPE,
                            env={**os.environ, "HF_HUB_OFFLINE": "1"}, text=True)


def test_sigkill_mid_commit_leaves_previous_version(tmp_path):
    path = tmp_path / "db"
    with herodb.open(path) as db:
        db.write_scene("house", small_house(50))
        before = _snapshot(db, 1)
    child = _child(HOOKED_WRITER, path)
    assert child.stdout.readline().strip() == "MID-COMMIT"
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=30)
    with herodb.open(path) as db:
        assert [(s.name, s.current_version, s.versions) for s in db.scenes()] == \
            [("house", 1, (1,))]
        assert _snapshot(db, 1) == before
        assert db.sql("SELECT count(*) AS n FROM store.objects")["n"][0].as_py() == 54
        assert db.sql("SELECT max(version) AS v FROM store.navnodes")["v"][0].as_py() == 1
        # the partial version's vector rows, written before the kill, are gone
        assert db.vectors._space(SPACE).count_rows("version >= 2") == 0
        assert db.vectors._space(SPACE).count_rows("to_version < 2147483647") == 0
        hits = db.scene("house").search(vector=[0, 1, 0, 0], layer="room", k=5)
        assert hits["node_id"].to_pylist()[0] == 11
        assert db.write_scene("house", small_house(5)) == 2


@pytest.mark.parametrize("seed", [0, 1])
def test_sigkill_at_random_moments_never_exposes_partial_versions(tmp_path, seed):
    path = tmp_path / "db"
    with herodb.open(path) as db:
        g = small_house(10)
        g.stats = {"n_objects": 14, "n_vectors": 16}
        db.write_scene("house", g)
    child = _child(LOOPING_WRITER, path)
    assert child.stdout.readline().strip() == "OPEN"
    time.sleep(random.Random(seed).uniform(1.0, 4.0))
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=30)
    with herodb.open(path) as db:
        [info] = db.scenes()
        assert info.current_version == max(info.versions)
        for v in info.versions:
            scene = db.scene("house", v)
            stats = scene.stats
            assert scene.counts()["objects"] == stats["n_objects"]
            assert len(scene.embedding_set(SPACE).node_ids) == stats["n_vectors"]
        committed = set(info.versions)
        stored = set(db.sql("SELECT DISTINCT version FROM store.objects")["version"]
                     .to_pylist())
        assert stored == committed
        # no vector row of the killed write is left, and none it closed stays closed
        space = db.vectors._space(SPACE)
        assert space.count_rows(f"version > {max(committed)}") == 0
        assert space.count_rows(f"to_version > {max(committed)} AND "
                                "to_version < 2147483647") == 0


# The child applies typed updates (relabel, move, push reports) until killed.
LOOPING_UPDATER = textwrap.dedent("""
    import sys
    sys.path[:0] = [{repo!r}, {tests!r}]
    import herodb
    db = herodb.open(sys.argv[1])
    print("OPEN", flush=True)
    for i in range(100000):
        v = db.scene("house").version + 1
        db.update("house", [{{"op": "set_label", "object_id": 21, "label": f"v{{v}}"}},
                            {{"op": "move_object", "object_id": 20,
                              "centroid": [1.0, 2.5 - 0.01 * (v % 10), 0.9]}},
                            {{"op": "set_movable", "object_id": 23, "movable": v % 2 == 0}}])
        if i == 0:
            print("COMMITTED", flush=True)
""")


@pytest.mark.parametrize("seed", [0, 1])
def test_sigkill_during_updates_leaves_old_or_whole_new_versions(tmp_path, seed):
    path = tmp_path / "db"
    with herodb.open(path) as db:
        db.write_scene("house", small_house(200))
        first = _snapshot(db, 1)
    child = _child(LOOPING_UPDATER, path)
    assert child.stdout.readline().strip() == "OPEN"
    # the kill lands after the first update committed, however loaded the machine is
    assert child.stdout.readline().strip() == "COMMITTED"
    time.sleep(random.Random(seed).uniform(1.0, 4.0))
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=30)
    with herodb.open(path) as db:
        [info] = db.scenes()
        assert info.current_version == max(info.versions)
        assert len(info.versions) > 1                 # some updates committed before the kill
        assert _snapshot(db, 1) == first
        for v in info.versions[1:]:
            scene = db.scene("house", v)
            objects = {o["object_id"]: o for o in scene.table("objects").to_pylist()}
            assert objects[21]["label"] == f"v{v}"                   # all three ops or none
            assert objects[20]["centroid"] == [1.0, 2.5 - 0.01 * (v % 10), 0.9]
            assert objects[23]["movable"] == (v % 2 == 0)
            nodes = [n for n in scene.table("navnodes").to_pylist() if n["object_id"] == 23]
            assert len(nodes) == (1 if v % 2 == 0 else 0)
            assert len(scene.embedding_set(SPACE).node_ids) == 206
        space = db.vectors._space(SPACE)
        assert space.count_rows(f"version > {max(info.versions)}") == 0
        assert space.count_rows(f"to_version > {max(info.versions)} AND "
                                "to_version < 2147483647") == 0
        # and the store takes the next update
        assert db.update("house", [{"op": "set_label", "object_id": 22, "label": "sofa"}]) \
            > info.versions[-1]
