"""Jobs are records in the database (a crash leaves them `lost`, not forgotten), the queue
is bounded, and a job that ends frees what it held (the frames a client streamed)."""
from __future__ import annotations

import gc
import json
import os
import signal
import subprocess
import sys
import threading
import time
import weakref
from pathlib import Path

import numpy as np
import pytest

import herodb
from factories import small_house
from herodb.errors import InvalidArgument, ResourceExhausted
from herodb.service.jobs import (CANCELLED, FAILED, LOST, RUNNING, SUCCEEDED, JobQueue,
                                 JobStore)
from herodb_client import Client
from service_env import TOKENS, client_for, fill

REPO = Path(__file__).resolve().parents[3]
CONFIG = {"embed": {"embedder": "none"}, "navigation": {"efficiency_threshold": 0.5}}


class Frames:
    """Stands in for a client's streamed frames (weakly referenceable)."""

    def __init__(self) -> None:
        self.data = np.zeros(1 << 20, np.uint8)


def _holding(frames: Frames, gate: threading.Event | None = None, fail: bool = False):
    def work(progress) -> int:
        progress("fusion", 0, 1)
        if gate is not None:
            gate.wait(10)
        progress("fusion", 1, 1)
        if fail:   # a HeroDBError: an internal error's logged traceback (kept by pytest's
            raise InvalidArgument("frame 3: bad pose")   # log capture) would hold the frames
        return 1
    work.frames = frames     # the closure holds the frames, as the servicer's does
    return work


def _final(q: JobQueue, job_id: str):
    return list(q.watch(job_id))[-1].job


def test_ended_jobs_free_their_frames(tmp_path):
    q = JobQueue()
    try:
        refs = []
        for outcome in ("succeed", "fail", "cancel-queued", "cancel-running"):
            gate = threading.Event()
            frames = Frames()
            refs.append(weakref.ref(frames))
            if outcome == "cancel-queued":
                blocker = threading.Event()
                first = q.submit("frames", "a", _holding(Frames(), blocker))
                job = q.submit("frames", "b", _holding(frames))
                q.cancel(job.job_id)
                blocker.set()
                _final(q, first.job_id)
            else:
                job = q.submit("frames", "s", _holding(frames, gate, fail=outcome == "fail"))
                if outcome == "cancel-running":
                    for e in q.watch(job.job_id):
                        if e.job.state == RUNNING:
                            break
                    q.cancel(job.job_id)
                gate.set()
            del frames
            state = _final(q, job.job_id).state
            assert state == {"succeed": SUCCEEDED, "fail": FAILED}.get(outcome, CANCELLED)
        gc.collect()
        assert [r() for r in refs] == [None] * 4
    finally:
        q.shutdown(1.0)


def test_queue_is_bounded(tmp_path):
    q = JobQueue(max_queued=3)
    gate = threading.Event()
    try:
        running = q.submit("frames", "s", _holding(Frames(), gate))
        for e in q.watch(running.job_id):
            if e.job.state == RUNNING:
                break
        queued = [q.submit("frames", "s", _holding(Frames())) for _ in range(3)]
        with pytest.raises(ResourceExhausted, match="already waiting"):
            q.submit("frames", "s", _holding(Frames()))
        assert len(q.list()) == 4
        gate.set()
        assert all(_final(q, j.job_id).state == SUCCEEDED for j in queued)
        q.submit("frames", "s", _holding(Frames()))   # room again
    finally:
        gate.set()
        q.shutdown(1.0)


def test_records_survive_a_restart(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        q = JobQueue(JobStore(db))
        done = q.submit("path", "house", lambda progress: db.write_scene("house", small_house()))
        assert _final(q, done.job_id).state == SUCCEEDED
        def boom(progress):
            raise ValueError("boom")
        failed = q.submit("frames", "x", boom)
        assert _final(q, failed.job_id).state == FAILED
        q.shutdown(1.0)
    with herodb.open(tmp_path / "db") as db:
        q = JobQueue(JobStore(db))
        try:
            listed = q.list()
            assert [j.job_id for j in listed] == [failed.job_id, done.job_id]
            got = q.get(done.job_id)
            assert (got.state, got.version, got.scene, got.kind) == (SUCCEEDED, 1, "house",
                                                                      "path")
            assert q.get(failed.job_id).error.startswith("internal error: ValueError")
            assert [j.job_id for j in q.list(state=FAILED)] == [failed.job_id]
            assert [e.job.state for e in q.watch(done.job_id)] == [SUCCEEDED]
            assert q.cancel(done.job_id).state == SUCCEEDED   # ended: nothing to cancel
        finally:
            q.shutdown(1.0)


def _serve(db: Path, *extra: str) -> tuple[subprocess.Popen, int]:
    env = {**os.environ, "HF_HUB_OFFLINE": "1",
           "PYTHONPATH": f"{REPO}{os.pathsep}{REPO / 'clients' / 'python'}"}
    proc = subprocess.Popen([sys.executable, "-m", "herodb.cli", "serve", "--db", str(db),
                             "--port", "0", *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    line = proc.stdout.readline()
    assert line.startswith("herodb serving on 127.0.0.1:"), proc.stderr.read()
    return proc, int(line.rsplit(":", 1)[1])


def test_kill_9_leaves_running_and_queued_jobs_lost(tmp_path, token_file):
    fill(tmp_path / "db")
    proc, port = _serve(tmp_path / "db", "--token-file", str(token_file))
    try:
        with Client(f"127.0.0.1:{port}", token=TOKENS["write"], timeout=60) as c:
            spec = "synthetic:seed=2,rooms=4,width=96,height=72,stride=2"
            running = c.start_ingest(spec, "half", config=CONFIG)
            queued = c.start_ingest(spec, "later", config=CONFIG)
            for event in c.watch_job(running.job_id, timeout=120):
                if event.progress and event.progress.done >= 2:
                    break
            assert {j.job_id: j.state for j in c.list_jobs()} == {
                running.job_id: "running", queued.job_id: "queued"}
            proc.send_signal(signal.SIGKILL)
            proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{REPO / 'clients' / 'python'}"}
    out = subprocess.run([sys.executable, "-m", "herodb.cli", "jobs", "--db",
                          str(tmp_path / "db"), "--format", "json"], capture_output=True,
                         text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    rows = {r["job_id"]: r for r in json.loads(out.stdout)}
    assert {k: r["state"] for k, r in rows.items()} == {running.job_id: LOST,
                                                        queued.job_id: LOST}
    assert "nothing of it was committed" in rows[running.job_id]["error"]
    with herodb.open(tmp_path / "db") as db:
        assert [s.name for s in db.scenes()] == ["house", "words"]


def test_list_jobs_rpc_and_cli(tmp_path, token_file):
    fill(tmp_path / "db")
    proc, port = _serve(tmp_path / "db", "--token-file", str(token_file))
    try:
        with Client(f"127.0.0.1:{port}", token=TOKENS["write"], timeout=60) as c:
            job = c.start_ingest("synthetic:seed=1,rooms=3,width=96,height=72,stride=30", "s",
                                 config=CONFIG)
            assert c.wait_job(job.job_id, timeout=300).state == "succeeded"
        with Client(f"127.0.0.1:{port}", token=TOKENS["read"], timeout=60) as c:
            listed = c.list_jobs(state="succeeded", scene="s")
            assert [j.job_id for j in listed] == [job.job_id] and listed[0].version == 1
            assert c.list_jobs(state="failed") == []
        env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{REPO / 'clients' / 'python'}",
               "HERODB_TOKEN": TOKENS["read"]}
        out = subprocess.run([sys.executable, "-m", "herodb.cli", "jobs", "--server",
                              f"127.0.0.1:{port}", "--format", "json"], capture_output=True,
                             text=True, env=env, timeout=120)
        assert out.returncode == 0, out.stderr
        assert [(r["job_id"], r["state"]) for r in json.loads(out.stdout)] == [
            (job.job_id, "succeeded")]
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(30)
