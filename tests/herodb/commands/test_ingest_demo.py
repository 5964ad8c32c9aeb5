"""`herodb ingest` and `herodb demo` end to end through the CLI entry point."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import herodb
from herodb.cli import main


def test_ingest_a_point_cloud_with_config_file_and_overrides(tmp_path, shared_data, capsys):
    vert = np.load(shared_data / "scannet-scene0000_00" / "scene0000_00_vert_all.npy")
    source = tmp_path / "room.npy"
    np.save(source, vert[::3].astype(np.float64))
    cfg = tmp_path / "ingest.toml"
    cfg.write_text('[embed]\nembedder = "none"\n[floors]\npeak_ratio = 0.5\n')
    argv = ["ingest", str(source), "--db", str(tmp_path / "db"), "--scene", "room",
            "--source-format", "pointcloud", "--format", "json", "--config", str(cfg),
            "--set", "rooms.min_room_area=2.0"]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["scene"] == "room" and summary["version"] == 1 and summary["floors"] == 1
    with herodb.open(tmp_path / "db") as db:
        scene = db.scene("room")
        assert scene.params["floors"]["peak_ratio"] == 0.5
        assert scene.params["rooms"]["min_room_area"] == 2.0
        assert scene.counts()["objects"] == summary["objects"] > 0


def test_ingest_refuses_bad_arguments(tmp_path, capsys):
    db = str(tmp_path / "db")
    assert main(["ingest", str(tmp_path), "--db", db, "--scene", "x", "--set", "floors.nope=1"]) == 2
    assert "floors.nope" in capsys.readouterr().err
    with pytest.raises(SystemExit):     # an output format only; the source's is --source-format
        main(["ingest", str(tmp_path), "--db", db, "--scene", "x", "--format", "pointcloud"])


def test_demo_builds_queries_and_draws_a_house(tmp_path):
    """In a fresh process, as `./dev demo` runs it (progress on a non-terminal: plain lines)."""
    proc = subprocess.run([sys.executable, "-m", "herodb.cli", "demo", "--quick", "--rooms", "3",
                           "--seed", "5"], capture_output=True, text=True, timeout=900,
                          stdin=subprocess.DEVNULL,
                          env={**os.environ, "XDG_DATA_HOME": str(tmp_path / "data")})
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "\r" not in proc.stderr
    db_dir = tmp_path / "data" / "herodb"
    png = db_dir / "demo-house-5.png"
    assert png.is_file() and png.stat().st_size > 10_000
    assert "search 'bedroom' (rooms)" in out and "plan " in out
    with herodb.open(db_dir) as db:
        counts = db.scene("demo-house-5").counts()
        assert counts["rooms"] >= 3 and counts["navnodes"] > 10
