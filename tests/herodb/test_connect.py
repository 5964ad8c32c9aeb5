"""`herodb.connect`: the same calls, results and errors on a directory and on a server;
read-only opens; a locked database that names its holder."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import herodb
from factories import small_house
from herodb.errors import DatabaseLocked, NotFound, PermissionDenied, QueryError
from herodb.service.server import ServerConfig, start

sys.path.insert(0, str(Path(__file__).parent / "service"))
from service_env import fill  # noqa: E402


@pytest.fixture(scope="module")
def served(tmp_path_factory, shared_data):
    """A database filled twice: one copy served (remote), one opened embedded."""
    root = tmp_path_factory.mktemp("connect")
    fill(root / "local")
    fill(root / "served")
    s = start(ServerConfig(db=root / "served", port=0, workers=4, ingest_root=shared_data))
    yield root / "local", f"grpc://127.0.0.1:{s.port}"
    s.stop(grace=2.0)


@pytest.fixture(scope="module")
def both(served):
    local, remote = served
    with herodb.connect(local, read_only=True) as a, herodb.connect(remote) as b:
        yield a, b


def _plain(value):
    return np.asarray(value).tolist() if isinstance(value, np.ndarray) else value


def test_kinds_by_target(both):
    embedded, remote = both
    assert isinstance(embedded, herodb.EmbeddedConnection)
    assert isinstance(remote, herodb.RemoteConnection)


def test_scenes_are_the_same(both):
    a, b = (c.scenes() for c in both)
    assert [s.name for s in a] == [s.name for s in b] == ["house", "words"]
    for x, y in zip(a, b):
        assert type(x) is type(y) is herodb.connection.t.SceneInfo
        assert (x.counts, x.current_version, [v.version for v in x.versions]) == \
            (y.counts, y.current_version, [v.version for v in y.versions])
        assert [v.spaces for v in x.versions] == [v.spaces for v in y.versions]


def test_search_ground_path_are_the_same(both):
    a, b = (c.scene("words") for c in both)
    assert a.search("fridge", k=3) == b.search("fridge", k=3)
    ga, gb = a.ground("find the bed in the bedroom"), b.ground("find the bed in the bedroom")
    assert type(ga) is type(gb) is herodb.GroundResult and ga == gb
    assert ga.objects[0].label == "bed"
    pa_, pb_ = (c.plan_path("house", (0.5, 1.5, 0.0), (7.5, 1.5, 0.0)) for c in both)
    assert type(pa_) is type(pb_) is herodb.PathResult
    for field in ("reachable", "length", "cost", "waypoints", "node_ids"):
        assert _plain(getattr(pa_, field)) == _plain(getattr(pb_, field)), field
    assert [i.object_id for i in pa_.interactions] == [i.object_id for i in pb_.interactions]


def test_query_and_sql_are_the_same(both):
    hql = "USE SCENE house MATCH (r:Room) RETURN r.label AS label ORDER BY label"
    a, b = (c.query(hql) for c in both)
    assert a.equals(b) and a.column("label").to_pylist() == ["bedroom", "kitchen"]
    a, b = (c.sql("SELECT count(*) AS n FROM objects") for c in both)
    assert a.to_pylist() == b.to_pylist()


def test_errors_are_the_same_classes(both):
    for conn in both:
        with pytest.raises(NotFound):
            conn.scene("nowhere").search("x", mode="text")
        with pytest.raises(QueryError):
            conn.query("USE SCENE house MATCH (o:Objekt) RETURN o")


def test_read_only_refuses_writes_both_ways(served, tmp_path):
    local, remote = served
    for target in (local, remote):
        with herodb.connect(target, read_only=True) as conn:
            with pytest.raises(PermissionDenied):
                conn.delete("house")
    assert [s.name for s in herodb.connect(local, read_only=True).scenes()] == ["house", "words"]


def test_ingest_and_delete_both_ways(served, tmp_path, shared_data):
    graph = sorted((shared_data / "mp3d-connectivity" / "connectivity").glob("*.json"))[0]
    for target in (tmp_path / "new", served[1]):
        with herodb.connect(target) as conn:
            version = conn.ingest(graph, "g", format="mp3d-connectivity")
            assert version == 1
            nodes = next(s for s in conn.scenes() if s.name == "g").counts["navnodes"]
            assert nodes > 10
            assert conn.delete("g") == herodb.DeleteResult(True, [])


def test_read_only_needs_a_database(tmp_path):
    with pytest.raises(NotFound, match="not a HeroDB database"):
        herodb.connect(tmp_path / "missing", read_only=True)
    with pytest.raises(NotFound):
        herodb.connect(tmp_path / "missing", create=False)
    assert not (tmp_path / "missing").exists()


def test_token_is_for_servers(tmp_path):
    with pytest.raises(herodb.HeroDBError, match="for a server"):
        herodb.connect(tmp_path / "db", token="x")


def _in_subprocess(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)


def test_several_reader_processes_share_a_database(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", small_house())
    code = (f"import herodb; c = herodb.connect({str(tmp_path / 'db')!r}, read_only=True); "
            "import time; n = len(c.scenes()); time.sleep(2); print(n)")
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(3)]
    outs = [p.communicate(timeout=120) for p in procs]
    assert [o.strip() for o, _ in outs] == ["1", "1", "1"], [e for _, e in outs]


def test_a_locked_database_names_the_process_holding_it(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", small_house())
        proc = _in_subprocess(f"import herodb; herodb.connect({str(tmp_path / 'db')!r}, "
                              "read_only=True)")
    assert "DatabaseLocked" in proc.stderr and "--server" in proc.stderr
    import os
    assert f"process {os.getpid()}" in proc.stderr
    assert issubclass(DatabaseLocked, herodb.HeroDBError)


def test_update_both_ways(served, tmp_path):
    local, remote = served
    fill(tmp_path / "db")
    for target in (tmp_path / "db", remote):
        with herodb.connect(target) as conn:
            [box] = conn.sql("SELECT object_id FROM objects WHERE label = 'carton' "
                             "AND scene_id = 1").to_pylist()
            before = next(s for s in conn.scenes() if s.name == "house").current_version
            version = conn.update("house", [{"op": "set_label", "object_id": box["object_id"],
                                             "label": "crate"}], expected_version=before)
            assert version == before + 1
            hits = conn.scene("house").search("crate", mode="text", k=1)
            assert hits[0].label == "crate"
            with pytest.raises(herodb.errors.Aborted):
                conn.update("house", [], expected_version=before)


def test_a_remote_watch_outlives_the_client_deadline(tmp_path):
    """Each WatchScene stream ends at the client's deadline (1 s here); the watch resumes
    after the last version it saw and misses none."""
    import threading
    import time

    fill(tmp_path / "db")
    s = start(ServerConfig(db=tmp_path / "db", port=0, workers=4))
    try:
        with herodb.connect(f"grpc://127.0.0.1:{s.port}", timeout=1.0) as c:
            seen: list[int] = []

            def write() -> None:
                with herodb.connect(f"grpc://127.0.0.1:{s.port}") as w:   # another client
                    for k in range(3):
                        time.sleep(1.3)
                        w.update("house", [{"op": "set_label", "object_id": 21,
                                            "label": f"table {k}"}])
            writer = threading.Thread(target=write)
            writer.start()
            for change in c.watch("house"):
                seen.append(change.version)
                if len(seen) == 3:
                    break
            writer.join()
        assert seen == [2, 3, 4]
    finally:
        s.stop(grace=1.0)
