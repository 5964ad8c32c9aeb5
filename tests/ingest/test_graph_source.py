"""A Matterport3D connectivity graph stored through `db.ingest` answers R2R shortest paths."""
from __future__ import annotations

import json

import numpy as np
import pytest

import herodb
from herodb.cli import main


@pytest.fixture(scope="module")
def r2r(shared_data):
    return json.loads((shared_data / "mp3d-connectivity" / "R2R_val_seen.json").read_text())


def test_stored_graph_reproduces_r2r_paths(tmp_path, shared_data, r2r):
    folder = shared_data / "mp3d-connectivity" / "connectivity"
    scan = r2r[0]["scan"]
    episodes = [e for e in r2r if e["scan"] == scan]
    with herodb.open(tmp_path / "db") as db:
        db.ingest(folder / f"{scan}_connectivity.json", scene=scan, format="mp3d-connectivity")
        scene = db.scene(scan)
        nodes = scene.table("navnodes").to_pydict()
        by_name = dict(zip(nodes["name"], nodes["navnode_id"]))
        name_of = {v: k for k, v in by_name.items()}
        assert scene.counts()["floors"] >= 1
        for e in episodes:
            path = scene.plan_path(by_name[e["path"][0]], by_name[e["path"][-1]])
            assert path.reachable
            assert [name_of[n] for n in path.node_ids] == e["path"]


def test_cli_path_between_points(tmp_path, shared_data, r2r, capsys):
    folder = shared_data / "mp3d-connectivity" / "connectivity"
    scan = r2r[0]["scan"]
    db = str(tmp_path / "db")
    assert main(["ingest", str(folder / f"{scan}_connectivity.json"), "--db", db, "--scene",
                 "b", "--source-format", "mp3d-connectivity"]) == 0
    capsys.readouterr()
    with herodb.open(db) as d:
        t = d.sql("SELECT x, y, z FROM navnodes ORDER BY navnode_id LIMIT 2").to_pylist()
    a, b = (",".join(str(v) for v in (r["x"], r["y"], r["z"])) for r in t)
    assert main(["path", "--db", db, "--scene", "b", "--from", a, "--to", b, "--format",
                 "json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["reachable"] is True
    assert np.asarray(out["waypoints"]).shape[1] == 3
    assert out["length"] >= np.linalg.norm(np.subtract(
        [float(v) for v in a.split(",")], [float(v) for v in b.split(",")])) - 1e-6
