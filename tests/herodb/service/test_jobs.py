"""The ingest job queue: one writer runs jobs in order, progress is streamed per stage,
cancellation and shutdown abandon a running job without committing anything, and readers
are served while a job runs."""
from __future__ import annotations

import threading

import pytest

import herodb
from factories import small_house
from herodb.errors import InvalidArgument
from herodb.service.jobs import CANCELLED, FAILED, RUNNING, SUCCEEDED, JobQueue

from service_env import client_for


@pytest.fixture
def db(tmp_path):
    d = herodb.open(tmp_path / "db")
    yield d
    d.close()


@pytest.fixture
def jobs():
    q = JobQueue()
    yield q
    q.shutdown(1.0)


def _write_after(db, name: str, steps: int, gate: threading.Event | None = None):
    """A job that reports `steps` progress units (waiting on `gate` after the first), then
    commits a scene: what an ingest does, in miniature."""
    def work(progress) -> int:
        for i in range(steps):
            progress("fusion", i, steps, f"frame {i}")
            if gate is not None:
                gate.wait(5)
        progress("graph", 1, 1, "")
        return db.write_scene(name, small_house())
    return work


def _wait_state(jobs, job_id, state, timeout=10.0):
    for event in jobs.watch(job_id):
        if event.job.state == state:
            return event.job
    assert jobs.get(job_id).state == state


def test_job_runs_and_streams_progress_per_stage(db, jobs):
    status = jobs.submit("path", "house", _write_after(db, "house", 3))
    events = list(jobs.watch(status.job_id))
    assert [e.job.state for e in events][0] == "queued"
    assert events[-1].job.state == SUCCEEDED and events[-1].job.version == 1
    fusion = [e.stage for e in events if e.stage and e.stage.stage == "fusion"]
    assert [(s.done, s.total) for s in fusion] == [(0, 3), (1, 3), (2, 3)]
    assert [s.stage for s in events[-1].job.stages] == ["fusion", "graph"]
    assert db.scene("house").version == 1


def test_failure_is_reported_with_its_status(db, jobs):
    def work(progress):
        raise InvalidArgument("frame 3: bad pose", field="pose")
    status = jobs.submit("frames", "x", work)
    final = list(jobs.watch(status.job_id))[-1].job
    assert final.state == FAILED and final.error_code == "INVALID_ARGUMENT"
    assert "frame 3" in final.error


def test_cancel_running_job_commits_nothing(db, jobs):
    gate = threading.Event()
    status = jobs.submit("path", "house", _write_after(db, "house", 5, gate))
    _wait_state(jobs, status.job_id, RUNNING)
    jobs.cancel(status.job_id)
    gate.set()
    final = list(jobs.watch(status.job_id))[-1].job
    assert final.state == CANCELLED and db.scenes() == []


def test_queued_job_cancelled_before_it_runs(db, jobs):
    gate = threading.Event()
    first = jobs.submit("path", "a", _write_after(db, "a", 2, gate))
    second = jobs.submit("path", "b", _write_after(db, "b", 1))
    assert jobs.cancel(second.job_id).state == CANCELLED
    gate.set()
    assert list(jobs.watch(first.job_id))[-1].job.state == SUCCEEDED
    assert [s.name for s in db.scenes()] == ["a"]


def test_shutdown_finishes_a_quick_job_and_abandons_a_slow_one(db):
    q = JobQueue()
    quick = q.submit("path", "quick", _write_after(db, "quick", 2))
    _wait_state(q, quick.job_id, SUCCEEDED)
    gate = threading.Event()                       # never set: the job would run forever
    slow = q.submit("path", "slow", _write_after(db, "slow", 1000, gate))
    queued = q.submit("path", "later", _write_after(db, "later", 1))
    _wait_state(q, slow.job_id, RUNNING)
    threading.Timer(0.3, gate.set).start()         # lets the job reach its next report
    q.shutdown(grace=0.1)
    assert q.get(slow.job_id).state == CANCELLED
    assert "shut down" in q.get(slow.job_id).error
    assert q.get(queued.job_id).state == CANCELLED
    assert [s.name for s in db.scenes()] == ["quick"]
    with pytest.raises(Exception, match="shutting down"):
        q.submit("path", "late", _write_after(db, "late", 1))


def test_reads_are_served_while_a_job_runs(fresh_server):
    gate = threading.Event()
    jobs = fresh_server.jobs
    status = jobs.submit("path", "more", _write_after(fresh_server.db, "more", 2, gate))
    _wait_state(jobs, status.job_id, RUNNING)
    with client_for(fresh_server) as c:
        for _ in range(5):
            assert c.search("house", "kitchen", mode="text")[0].node_id == 10
            assert c.plan_path("house", 30, 37).reachable
        assert c.get_job(status.job_id).state == "running"
        gate.set()
        final = c.wait_job(status.job_id)
        assert final.state == "succeeded" and final.version == 1
        assert c.get_scene("more").counts["objects"] == 4
