"""ingest-many: manifests, the in-process run, a broken capture among good ones, idempotent
re-runs (the source/config fingerprint in the version's stats)."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

import herodb
from herodb.errors import InvalidArgument
from ingest.fleet import fingerprint, read_manifest, run_manifest

ROOT = Path(__file__).resolve().parents[2]
TINY = "synthetic:seed={seed},rooms=3,width=64,height=48,stride=40"
NO_EMBED = "none"


def _mp3d(shared_data, scan: str) -> str:
    return str(shared_data / "mp3d-connectivity" / "connectivity" / f"{scan}_connectivity.json")


def _write_csv(path: Path, rows: list[list[str]],
               header: tuple[str, ...] = ("path", "scene", "source_format", "embed.embedder")) -> Path:
    with path.open("w", newline="") as f:
        csv.writer(f).writerows([header, *rows])
    return path


def test_csv_and_json_manifests_read_the_same_captures(tmp_path, shared_data):
    scan = _mp3d(shared_data, "17DRP5sb8fy")
    manifest = _write_csv(tmp_path / "m.csv", [[scan, "a", "", ""],
                                               [TINY.format(seed=1), "b", "", "none"]])
    js = tmp_path / "m.json"
    js.write_text(json.dumps([{"path": scan, "scene": "a"},
                              {"path": TINY.format(seed=1), "scene": "b",
                               "config": {"embed": {"embedder": "none"}}}]))
    a, b = read_manifest(manifest), read_manifest(js)
    assert [(c.path, c.scene, c.source_format) for c in a] == \
        [(c.path, c.scene, c.source_format) for c in b]
    assert a[1].config().embed.embedder == b[1].config().embed.embedder == "none"
    assert fingerprint(a[1]) == fingerprint(b[1]) != fingerprint(a[0])


def test_relative_paths_resolve_against_the_manifest(tmp_path):
    (tmp_path / "caps").mkdir()
    m = _write_csv(tmp_path / "caps" / "m.csv", [["../x/scan", "s", "7scenes", ""]])
    assert read_manifest(m)[0].path == str((tmp_path / "x" / "scan").resolve())


@pytest.mark.parametrize("body, fragments", [
    ("scene,source_format\nx,\n", ["m.csv", "lacks ['path']"]),
    ("path,scene,colour\np,x,red\n", ["m.csv", "'colour'"]),
    ("path,scene\np,x\nq,x\n", ["m.csv", "row 2", "also on row 1"]),
    ("path,scene\n,x\n", ["row 1", "empty path"]),
    ("path,scene,fusion.voxel_size\np,x,big\n", ["row 1", "fusion.voxel_size"]),
    ("path,scene\n", ["no captures"]),
])
def test_bad_manifests_name_file_row_and_field(tmp_path, body, fragments):
    m = tmp_path / "m.csv"
    m.write_text(body)
    with pytest.raises(InvalidArgument) as err:
        read_manifest(m)
    for f in fragments:
        assert f in str(err.value)


def test_in_process_run_commits_good_captures_reports_the_broken_one_and_skips_on_rerun(
        tmp_path, shared_data):
    m = _write_csv(tmp_path / "m.csv", [
        [_mp3d(shared_data, "17DRP5sb8fy"), "mp3d-a", "", ""],
        [str(tmp_path / "no-such-capture"), "broken", "7scenes", ""],
        [TINY.format(seed=1), "house-1", "", NO_EMBED],
    ])
    captures = read_manifest(m)
    with herodb.open(tmp_path / "db") as db:
        out = {o.scene: o for o in run_manifest(db, captures)}
        assert out["mp3d-a"].status == out["house-1"].status == "committed"
        assert out["broken"].status == "failed" and "no-such-capture" in out["broken"].error
        assert out["broken"].attempts == 1          # an input error is not retried
        assert sorted(s.name for s in db.scenes()) == ["house-1", "mp3d-a"]
        scene = db.scene("house-1")
        assert scene.stats["fleet"]["fingerprint"] == fingerprint(captures[2])
        assert len(scene.table("rooms")) >= 1 and len(scene.table("navnodes")) > 0

        again = {o.scene: o for o in run_manifest(db, captures)}
        assert again["mp3d-a"].status == again["house-1"].status == "skipped"
        assert again["broken"].status == "failed"
        assert db.scene("house-1").version == 1

        # a changed config is a different fingerprint: that scene is built again
        captures[2].overrides.append("navigation.robot_radius=0.25")
        third = {o.scene: o for o in run_manifest(db, captures)}
        assert third["house-1"].status == "committed" and third["house-1"].version == 2
        assert third["mp3d-a"].status == "skipped"


def test_embeddings_travel_with_the_payload(tmp_path):
    from ingest.fleet import Capture, build_payload, commit_payload

    capture = Capture(TINY.format(seed=2), "h", overrides=[])     # embedder "auto": MiniLM text
    payload = build_payload(capture, fingerprint(capture))
    with herodb.open(tmp_path / "db") as db:
        commit_payload(db, "h", payload)
        scene = db.scene("h")
        assert payload["embeddings"] and scene.stats["embedder"]
        es = scene.embedding_set(scene.embeddings[0]["model_id"])
        sent = payload["embeddings"][0]
        assert es.vectors.shape == (sent.num_rows, sent.schema.field("vector").type.list_size)
        assert sorted(es.node_ids.tolist()) == sorted(sent.column("node_id").to_pylist())


def test_cli_exit_code_progress_lines_and_table(tmp_path, shared_data):
    m = _write_csv(tmp_path / "m.csv", [
        [_mp3d(shared_data, "1LXtFkjw3qL"), "one", "", ""],
        [str(tmp_path / "missing"), "two", "", ""],
    ])
    env = {**os.environ, "PYTHONPATH": f"{ROOT}:{ROOT / 'clients' / 'python'}"}
    cmd = [sys.executable, "-m", "herodb.cli", "ingest-many", str(m), "--db", str(tmp_path / "db"),
           "--format", "json"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 1, r.stderr
    rows = {row["scene"]: row for row in json.loads(r.stdout)}
    assert rows["one"]["status"] == "committed" and rows["two"]["status"] == "failed"
    assert "missing" in rows["two"]["error"]
    assert "one: committed" in r.stderr and "two: failed" in r.stderr
    assert "1 committed, 0 skipped, 1 failed" in r.stderr
    r = subprocess.run(cmd[:-2] + ["--workers", "2"], capture_output=True, text=True, env=env,
                       timeout=300)
    assert r.returncode == 2 and "--workers needs --ray" in r.stderr


@pytest.mark.timeout(900)
def test_ray_workers_verify_through_the_runs_text_model_and_build_the_same_scenes(tmp_path):
    """On Ray the text verifier's model is the driver's, one for the run, reached through the
    relay actor: every scene comes out as the in-process run builds it (the same movability
    verdicts and scores, nav graphs)."""
    pytest.importorskip("ray")
    from ingest.fleet import LOCAL_RAY_CONFIG, Capture

    config = dict(LOCAL_RAY_CONFIG)
    house = "synthetic:seed={seed},rooms=3,width=128,height=96,stride=20"   # with candidates
    captures = [Capture(house.format(seed=s), f"h{s}", overrides=[f"embed.embedder={NO_EMBED}"])
                for s in (1, 2)]
    built = {}
    for mode, address in (("process", None), ("ray", "local")):
        with herodb.open(tmp_path / mode) as db:
            outcomes = run_manifest(db, captures, ray_address=address,
                                    workers=2 if address else None)
            assert [o.status for o in outcomes] == ["committed"] * 2, outcomes
            assert all(o.worker and 0 < o.started_at <= o.finished_at for o in outcomes)
            assert all({"fusion", "objects", "navigation"} <= set(o.stage_cpu_s)
                       and all(v >= 0 for v in o.stage_cpu_s.values()) for o in outcomes)
            built[mode] = {c.scene: (db.scene(c.scene).stats["verifier_calls"],
                                     db.scene(c.scene).table("objects").select(
                                         ["movable", "movability_score"]).to_pylist(),
                                     len(db.scene(c.scene).table("navnodes")))
                           for c in captures}
    assert LOCAL_RAY_CONFIG == config       # Ray wrote its session's settings into a copy
    assert sum(calls for calls, _, _ in built["process"].values()) > 0
    for scene, (calls, objects, navnodes) in built["process"].items():
        r_calls, r_objects, r_navnodes = built["ray"][scene]
        assert (r_calls, r_navnodes) == (calls, navnodes)
        assert [o["movable"] for o in r_objects] == [o["movable"] for o in objects]
        # the same model; only its process (threads) differs
        assert [o["movability_score"] is None for o in r_objects] == \
            [o["movability_score"] is None for o in objects]
        scores = [[o["movability_score"] for o in objs if o["movability_score"] is not None]
                  for objs in (r_objects, objects)]
        assert scores[0] == pytest.approx(scores[1], abs=1e-5)


def test_a_workers_text_handle_asks_the_relay_once_per_text(monkeypatch):
    """A worker process asks the run's text model only for texts it has not had: every build
    asks for the verifier's prompts again, and houses share labels."""
    import numpy as np

    import ingest.fleet_texts as fleet_texts

    asked: list[list[str]] = []

    class Handle(fleet_texts.RemoteTextEmbedder):
        def _ask(self, texts):
            asked.append(list(texts))
            return np.array([[len(t), t.count("a")] for t in texts], np.float32).reshape(-1, 2)

    monkeypatch.setattr(fleet_texts, "_TEXT_VECTORS", {})
    first, second = Handle(None, "m"), Handle(None, "m")
    np.testing.assert_array_equal(first.embed_text(["a bed", "a sofa", "a bed"]),
                                  [[5, 1], [6, 2], [5, 1]])
    np.testing.assert_array_equal(second.embed_text(["a sofa", "a carton"]), [[6, 2], [8, 2]])
    np.testing.assert_array_equal(second.embed_text(["a bed"]), [[5, 1]])
    assert asked == [["a bed", "a sofa"], ["a carton"]]
    assert Handle(None, "other").embed_text(["a bed"]).shape == (1, 2)   # per model
    assert asked[-1] == ["a bed"]
    assert first.embed_text([]).shape == (0, 2) and asked[-1] == []


def test_a_freed_ray_worker_builds_the_next_capture_while_the_driver_commits(
        tmp_path, shared_data, monkeypatch):
    """The driver submits the next capture before it commits the finished one: with one worker
    and a commit held for a while, the second build starts during the first commit."""
    pytest.importorskip("ray")
    from ingest import fleet
    from ingest.fleet import Capture

    committed_at: dict[str, float] = {}
    plain = fleet.commit_payload

    def held_commit(db, scene, payload):
        if not committed_at:
            time.sleep(3.0)         # far longer than handing a task to an idle worker
        version = plain(db, scene, payload)
        committed_at[scene] = time.time()
        return version

    monkeypatch.setattr(fleet, "commit_payload", held_commit)
    captures = [Capture(_mp3d(shared_data, scan), scan) for scan in ("17DRP5sb8fy", "1LXtFkjw3qL")]
    with herodb.open(tmp_path / "db") as db:
        first, second = run_manifest(db, captures, ray_address="local", workers=1)
    assert first.status == second.status == "committed"
    assert first.worker == second.worker
    assert second.started_at < committed_at[first.scene]   # main: started after it
