"""`herodb update`, `herodb watch` and `herodb compact` in fresh subprocesses, the way a user
runs them, embedded and against a server."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import herodb
from factories import small_house

REPO = Path(__file__).resolve().parents[3]


def _herodb(*argv: str, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(REPO), str(REPO / "clients" / "python"), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "herodb.cli", *argv], capture_output=True,
                          text=True, timeout=timeout, env=env)


def test_update_watch_compact_embedded(tmp_path):
    db = str(tmp_path / "db")
    with herodb.open(db) as d:
        d.write_scene("house", small_house())
    op = json.dumps({"op": "set_movable", "object_id": 23, "movable": False})
    done = _herodb("update", "house", "--op", op, "--expected-version", "1", "--db", db,
                   "--format", "json")
    assert done.returncode == 0, done.stderr
    # the carton, its interactive node, and the waypoints 33 and 34 that lost their edge to it
    assert json.loads(done.stdout) == {"scene": "house", "version": 2, "ops": ["set_movable"],
                                       "changed_node_ids": [23, 33, 34, 50]}
    stale = _herodb("update", "house", "--op", op, "--expected-version", "1", "--db", db)
    assert stale.returncode == 2 and "Aborted" in stale.stderr and "version 2" in stale.stderr
    bad = _herodb("update", "house", "--op", '{"op": "move_object", "object_id": 23}',
                  "--db", db)
    assert bad.returncode == 2 and "ops[0].centroid" in bad.stderr
    label = json.dumps({"op": "set_label", "object_id": 21, "label": "desk"})
    assert _herodb("update", "house", "--op", label, "--db", db).returncode == 0
    feed = _herodb("watch", "house", "--from-version", "1", "--count", "2", "--db", db,
                   "--format", "json")
    assert feed.returncode == 0, feed.stderr
    lines = [json.loads(x) for x in feed.stdout.splitlines()]
    assert [(x["version"], x["ops"]) for x in lines] == [(2, ["set_movable"]),
                                                         (3, ["set_label"])]
    compact = _herodb("compact", "house", "--keep", "1", "--db", db, "--format", "json")
    assert compact.returncode == 0, compact.stderr
    assert json.loads(compact.stdout)["versions"] == [3]


def test_update_and_watch_through_a_server(tmp_path):
    from herodb.service.server import ServerConfig, start
    with herodb.open(tmp_path / "db") as d:
        d.write_scene("house", small_house())
    tokens = tmp_path / "tokens.txt"
    tokens.write_text("w-token write\n")
    server = start(ServerConfig(db=tmp_path / "db", port=0, token_file=tokens, workers=4))
    try:
        (tmp_path / "token").write_text("w-token\n")
        remote = ["--server", f"127.0.0.1:{server.port}", "--token-file",
                  str(tmp_path / "token"), "--format", "json"]
        op = json.dumps({"op": "set_label", "object_id": 21, "label": "desk"})
        done = _herodb("update", "house", "--op", op, "--expected-version", "1", *remote)
        assert done.returncode == 0, done.stderr
        assert json.loads(done.stdout)["version"] == 2
        stale = _herodb("update", "house", "--op", op, "--expected-version", "1", *remote)
        assert stale.returncode == 2 and "Aborted" in stale.stderr
        feed = _herodb("watch", "house", "--from-version", "0", "--count", "0", *remote)
        assert feed.returncode == 0 and feed.stdout == ""
        feed = _herodb("watch", "house", "--from-version", "1", "--count", "1", *remote)
        assert feed.returncode == 0, feed.stderr
        assert json.loads(feed.stdout)["version"] == 2
    finally:
        server.stop(grace=2.0)
