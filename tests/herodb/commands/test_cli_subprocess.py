"""Every `herodb` command the way a user runs it: a fresh process, its exit code, its stdout
and stderr. Remote commands talk to a server started in this test process (it holds the
keyword embedder of service_env, so grounding is hand-checkable); embedded ones open their
own database directory."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import herodb
from factories import small_house
from herodb.service.server import ServerConfig, start

sys.path.insert(0, str(Path(__file__).parents[1] / "service"))
from service_env import fill  # noqa: E402


def herodb_cli(*args: str, stdin: str | None = None, env: dict | None = None,
               timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "herodb.cli", *args], input=stdin,
                          stdin=None if stdin is not None else subprocess.DEVNULL,
                          capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})


def ok(*args: str, **kw) -> str:
    proc = herodb_cli(*args, **kw)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def as_json(*args: str, **kw):
    return json.loads(ok(*args, "--format", "json", **kw))


@pytest.fixture(scope="module")
def db(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("cli") / "db"
    with herodb.open(path) as d:
        d.write_scene("house", small_house())
        d.write_scene("house", small_house(2))
    return str(path)


@pytest.fixture(scope="module")
def server(tmp_path_factory, shared_data):
    path = tmp_path_factory.mktemp("served") / "db"
    fill(path)
    s = start(ServerConfig(db=path, port=0, workers=4,
                           ingest_root=shared_data / "mp3d-connectivity"))
    yield f"127.0.0.1:{s.port}"
    s.stop(grace=2.0)


@pytest.fixture(scope="module")
def graph(shared_data) -> str:
    return str(sorted((shared_data / "mp3d-connectivity" / "connectivity").glob(
        "*_connectivity.json"))[0])


def test_version_and_help():
    assert ok("--version").strip() == f"herodb {herodb.__version__}"
    first = ok("--help").split("\n\n")[1].replace("\n", " ")
    assert first.endswith("export and import them.")
    assert "shell" in ok("--help")


def test_scenes_embedded_env_and_remote(db, server):
    [row] = as_json("scenes", "--db", db)
    assert row["name"] == "house" and row["versions"] == [1, 2] and row["objects"] == 6
    assert as_json("scenes", env={"HERODB_DB": db}) == [row]
    remote = as_json("scenes", env={"HERODB_SERVER": server})
    assert [r["name"] for r in remote] == ["house", "words"]


def test_read_commands_refuse_a_directory_that_is_not_a_database(tmp_path):
    proc = herodb_cli("scenes", "--db", str(tmp_path / "typo"))
    assert proc.returncode == 2 and "not a HeroDB database" in proc.stderr
    assert not (tmp_path / "typo").exists()
    proc = herodb_cli("sql", "SELECT 1")
    assert proc.returncode == 2 and "HERODB_DB" in proc.stderr


def test_search_with_a_negative_vector_and_remote_text(db, server):
    hits = as_json("search", "--vector", "-0.1,1,0.1,0", "--db", db, "--scene", "house",
                   "-k", "1", "--layer", "room")
    assert [h["label"] for h in hits] == ["bedroom"]
    hits = as_json("search", "fridge", "--server", server, "--scene", "words", "-k", "1",
                   "--layer", "object")
    assert hits[0]["label"] == "refrigerator"


def test_ground_remote(server):
    g = as_json("ground", "find the bed in the bedroom", "--server", server, "--scene", "words")
    assert g["rooms"][0]["label"] == "bedroom" and g["objects"][0]["label"] == "bed"


def test_path_from_negative_coordinates(db):
    p = as_json("path", "--db", db, "--scene", "house", "--from", "-0.5,1.5,0", "--to",
                "7.5,1.5,0")
    assert p["reachable"] and p["start_snap"] > 0.5      # snapped onto the graph


def test_query_from_a_file_and_sql_from_stdin(db, tmp_path):
    f = tmp_path / "q.hql"
    f.write_text("USE SCENE house\nMATCH (r:Room) RETURN r.label AS label ORDER BY label\n")
    assert as_json("query", "-f", str(f), "--db", db) == [{"label": "bedroom"},
                                                          {"label": "kitchen"}]
    out = ok("sql", "--db", db, "--format", "csv",
             stdin="SELECT count(*) AS n FROM rooms")
    assert out.splitlines() == ["n", "2"]


def test_shell_runs_a_piped_script(db):
    script = (".mode csv\nSELECT label\n  FROM objects\n"
              "  ORDER BY label LIMIT 2;\n"
              "USE SCENE house MATCH (r:Room) RETURN r.label AS l ORDER BY l;\n"
              ".scenes\nSELEC 1;\n.quit\nSELECT 'not reached';\n")
    proc = herodb_cli("shell", "--db", db, stdin=script)
    assert proc.returncode == 1                       # one statement failed
    assert proc.stdout.splitlines()[:6] == ["label", "bed", "box", "l", "bedroom", "kitchen"]
    assert "house" in proc.stdout and "not reached" not in proc.stdout
    assert "Error: QueryError" in proc.stderr and "SELEC" in proc.stderr


def test_ingest_embedded_and_remote(tmp_path, graph, server):
    out = as_json("ingest", graph, "--db", str(tmp_path / "new"), "--scene", "b",
                  "--source-format", "mp3d-connectivity")
    assert out["version"] == 1 and out["navnodes"] > 10
    remote = as_json("ingest", graph, "--server", server, "--scene", "b2",
                     "--source-format", "mp3d-connectivity", "--set", "rooms.min_room_area=2.0")
    assert remote["version"] == 1 and remote["navnodes"] == out["navnodes"]


def test_delete_asks_unless_yes(tmp_path, server):
    path = tmp_path / "db"
    with herodb.open(path) as d:
        d.write_scene("house", small_house())
        d.write_scene("house", small_house(1))
    proc = herodb_cli("delete", "house", "--version", "1", "--db", str(path))
    assert proc.returncode == 2 and "--yes" in proc.stderr
    out = as_json("delete", "house", "--version", "1", "--db", str(path), "--yes")
    assert out["remaining_versions"] == [2]
    out = as_json("delete", "house", "--server", server, "--yes")
    assert out["deleted"] == "house" and out["remaining_versions"] == []


def test_export_and_import(db, tmp_path):
    ok("export", "house", str(tmp_path / "bundle"), "--version", "1", "--db", db)
    out = as_json("import", str(tmp_path / "bundle"), "--scene", "copy", "--db",
                  str(tmp_path / "db2"))
    assert out == {"scene": "copy", "version": 1}


def test_house(tmp_path):
    info = as_json("house", "--seed", "3", "--rooms", "3", "--out", str(tmp_path / "h.png"))
    assert (tmp_path / "h.png").stat().st_size > 10_000 and len(info["room_list"]) >= 3


def test_serve_advertises_itself_to_a_locked_database(db, tmp_path):
    server = subprocess.Popen([sys.executable, "-m", "herodb.cli", "serve", "--db", db,
                               "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True)
    try:
        line = server.stdout.readline()
        assert line.startswith("herodb serving on 127.0.0.1:"), server.stderr.read()
        address = line.split()[-1]
        assert json.loads((Path(db) / "server.json").read_text())["address"] == address
        locked = herodb_cli("scenes", "--db", db)
        assert locked.returncode == 2 and "DatabaseLocked" in locked.stderr
        assert f"--server {address}" in locked.stderr
        assert [r["name"] for r in as_json("scenes", "--server", address)] == ["house"]
    finally:
        server.send_signal(signal.SIGTERM)
        server.wait(timeout=60)
    assert server.returncode == 0 and not (Path(db) / "server.json").exists()
