"""Ingest over gRPC: frames streamed by the client, a server-side source, bad streams refused,
and a SIGTERM that abandons a running job without committing it."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import grpc
import numpy as np
import pytest

import herodb
from service_env import TOKENS, client_for, fill
from herodb_client import Client, HeroDBClientError, frame_message
from herodb_client.pb import herodb_pb2 as pb
from ingest.sources import open_source

# No text embedder (loading MiniLM takes longer than the test); a finite efficiency threshold
# because the default (NaN) is not JSON and the store refuses to record it as a parameter.
CONFIG = {"embed": {"embedder": "none"}, "navigation": {"efficiency_threshold": 0.5}}
SYNTHETIC = "synthetic:seed=1,rooms=3,width=96,height=72,stride=30"


@pytest.fixture(scope="module")
def frames():
    return list(open_source(SYNTHETIC).frames())


def test_ingest_streamed_frames(fresh_server, frames):
    assert 5 <= len(frames) <= 30
    with client_for(fresh_server, "write") as c:
        job = c.ingest_frames("streamed", frames, config=CONFIG, source="robot-7")
        assert job.state in ("queued", "running") and job.frames == len(frames)
        events = list(c.watch_job(job.job_id, timeout=300))
        final = events[-1].job
        assert final.state == "succeeded", final.error
        stages = [e.progress.stage for e in events if e.progress]
        assert stages[0] == "fusion" and "navigation" in stages
        fusion = [e.progress for e in events if e.progress and e.progress.stage == "fusion"]
        assert any(p.done == p.total == len(frames) for p in fusion)   # every frame fused
        info = c.get_scene("streamed")
        assert info.current_version == final.version == 1
        assert info.counts["frames"] == len(frames) and info.counts["rooms"] >= 1
        assert info.versions[0].source == "client-frames"
        assert c.list_nodes("streamed", "navnode")


def test_bad_streams_are_refused_and_queue_nothing(fresh_server, frames):
    with client_for(fresh_server, "write") as c:
        with pytest.raises(HeroDBClientError) as e:
            c.ingest_frames("s", [], config=CONFIG)
        assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT and "no frames" in e.value.details
        good = frame_message(frames[0].color, frames[0].depth, frames[0].intrinsics,
                             frames[0].pose, png=False)
        short = pb.FrameData()
        short.CopyFrom(good)
        short.depth = good.depth[:-2]
        with pytest.raises(HeroDBClientError) as e:
            c.ingest_frames("s", [good, short])
        assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT
        assert "frame 1" in e.value.details and "depth" in e.value.details
        bent = pb.FrameData()
        bent.CopyFrom(good)
        pose = np.asarray(good.pose).reshape(4, 4)
        pose[:3, :3] *= 2
        bent.pose[:] = pose.reshape(-1).tolist()
        with pytest.raises(HeroDBClientError) as e:
            c.ingest_frames("s", [bent])
        assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT and "pose" in e.value.details
    assert fresh_server.jobs.get_all() == []


def test_frames_round_trip_exactly(frames):
    from herodb.service.frames import decode_frame
    f = frames[0]
    for png in (True, False):
        back = decode_frame(frame_message(f.color, f.depth, f.intrinsics, f.pose, png=png), 0)
        assert np.array_equal(back.color, f.color)
        valid = np.isfinite(f.depth) & (f.depth > 0)
        np.testing.assert_allclose(back.depth[valid], f.depth[valid], atol=5e-4)
        np.testing.assert_allclose(back.pose, f.pose, atol=1e-9)


def test_start_ingest_from_server_path(fresh_server):
    with client_for(fresh_server, "write") as c:
        with pytest.raises(HeroDBClientError) as e:
            c.start_ingest("/no/such/capture", "x")   # no --ingest-root: no server paths
        assert e.value.code == grpc.StatusCode.PERMISSION_DENIED
        with pytest.raises(HeroDBClientError) as e:
            c.start_ingest(SYNTHETIC, "x", format="no-such-format")
        assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT
        job = c.start_ingest(SYNTHETIC, "served", config=CONFIG)
        final = c.wait_job(job.job_id, timeout=300)
        assert final.state == "succeeded", final.error
        assert c.get_scene("served").counts["objects"] > 0


def _serve(db: Path, *extra: str) -> tuple[subprocess.Popen, int]:
    proc = subprocess.Popen([sys.executable, "-m", "herodb.cli", "serve", "--db", str(db),
                             "--port", "0", *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "HF_HUB_OFFLINE": "1"})
    line = proc.stdout.readline()
    assert line.startswith("herodb serving on 127.0.0.1:"), proc.stderr.read()
    return proc, int(line.rsplit(":", 1)[1])


@pytest.mark.parametrize("stage", ["fusion", "objects"])
def test_sigterm_abandons_the_running_job(tmp_path, token_file, stage):
    """In the objects stage the text verifier's model is still loading on a thread: that load
    must hold up neither the cancelled job nor the server's exit."""
    fill(tmp_path / "db")
    proc, port = _serve(tmp_path / "db", "--token-file", str(token_file), "--grace", "0.5")
    try:
        with Client(f"127.0.0.1:{port}", token=TOKENS["write"], timeout=60) as c:
            job = c.start_ingest("synthetic:seed=2,rooms=4,width=96,height=72,stride=2",
                                 "half", config=CONFIG)
            for event in c.watch_job(job.job_id, timeout=120):
                if event.progress and event.progress.stage == stage and \
                        (stage != "fusion" or event.progress.done >= 2):
                    break
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    log = proc.stderr.read()
    assert "abandoning job" in log
    with herodb.open(tmp_path / "db") as db:
        assert [s.name for s in db.scenes()] == ["house", "words"]
        assert db.sql("SELECT count(*) AS n FROM store.scene_versions")["n"][0].as_py() == 2
        jobs = db.sql("SELECT state FROM store.jobs")["state"].to_pylist()
    assert jobs in (["cancelled"], ["running"])   # running: not stopped yet when it exited
