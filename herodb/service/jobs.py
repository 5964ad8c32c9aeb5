"""The ingest job queue: one writer thread runs jobs in order while readers are served by the
RPC thread pool (the store never blocks readers on a write).

Cancellation (by a client, or by a shutdown that cannot wait) sets an event that the job's
progress callback checks: the pipeline stops at its next progress report with `Cancelled`
and, as `write_scene` is atomic, nothing of the job is committed."""
from __future__ import annotations

import itertools
import logging
import queue
import threading
import time
import uuid
from dataclasses import dataclass, field, replace
from typing import Callable

from herodb.errors import Cancelled, HeroDBError, NotFound

log = logging.getLogger(__name__)

QUEUED, RUNNING, SUCCEEDED, FAILED, CANCELLED = ("queued", "running", "succeeded", "failed",
                                                 "cancelled")
FINAL = (SUCCEEDED, FAILED, CANCELLED)
Work = Callable[[Callable[..., None]], int]   # work(progress) -> committed version


@dataclass
class Stage:
    stage: str
    done: int = 0
    total: int = 0
    message: str = ""

    @property
    def fraction(self) -> float:
        return min(1.0, self.done / self.total) if self.total > 0 else 0.0


@dataclass
class JobStatus:
    """A snapshot of a job (what GetJob and WatchJob report)."""

    job_id: str
    kind: str                       # "path" or "frames"
    scene: str
    state: str = QUEUED
    version: int = 0
    error: str = ""
    error_code: str = ""
    stages: list[Stage] = field(default_factory=list)
    frames: int = 0
    created_at: float = field(default_factory=time.time)
    started_at: float | None = None
    finished_at: float | None = None


@dataclass
class Event:
    seq: int
    job: JobStatus
    stage: Stage | None


class _Job:
    def __init__(self, status: JobStatus, work: Work) -> None:
        self.status, self.work = status, work
        self.cancel = threading.Event()
        self.events: list[Event] = []


class JobQueue:
    def __init__(self, max_events: int = 10_000) -> None:
        self._jobs: dict[str, _Job] = {}
        self._queue: queue.Queue[_Job | None] = queue.Queue()
        self._changed = threading.Condition()
        self._seq = itertools.count(1)
        self._max_events = max_events
        self._closing = False
        self._thread = threading.Thread(target=self._run, name="herodb-writer", daemon=True)
        self._thread.start()

    # -- client side ------------------------------------------------------------------------
    def submit(self, kind: str, scene: str, work: Work, frames: int = 0) -> JobStatus:
        if self._closing:
            raise Cancelled("the server is shutting down and accepts no new jobs")
        job = _Job(JobStatus(uuid.uuid4().hex, kind, scene, frames=frames), work)
        with self._changed:
            self._jobs[job.status.job_id] = job
            self._publish(job, None)
        self._queue.put(job)
        log.info("job %s queued: %s ingest into scene %r", job.status.job_id, kind, scene)
        return self.get(job.status.job_id)

    def get_all(self) -> list[JobStatus]:
        with self._changed:
            return [_snapshot(j.status) for j in self._jobs.values()]

    def get(self, job_id: str) -> JobStatus:
        with self._changed:
            return _snapshot(self._job(job_id).status)

    def cancel(self, job_id: str) -> JobStatus:
        with self._changed:
            job = self._job(job_id)
            if job.status.state not in FINAL:
                job.cancel.set()
                if job.status.state == QUEUED:
                    self._finish(job, CANCELLED, "cancelled before it started")
        return self.get(job_id)

    def watch(self, job_id: str, active: Callable[[], bool] = lambda: True,
              poll: float = 0.5):
        """Yield every event of the job from its start until it ends (or `active()` fails)."""
        seen = 0
        while True:
            with self._changed:
                job = self._job(job_id)
                while len(job.events) <= seen and job.status.state not in FINAL and active():
                    self._changed.wait(poll)
                fresh = job.events[seen:]
                seen = len(job.events)
                done = job.status.state in FINAL and not fresh
            yield from fresh
            if done or not active():
                return
            if fresh and fresh[-1].job.state in FINAL:
                return

    # -- writer side ------------------------------------------------------------------------
    def _run(self) -> None:
        while (job := self._queue.get()) is not None:
            with self._changed:
                if job.status.state != QUEUED:
                    continue
                job.status.state, job.status.started_at = RUNNING, time.time()
                self._publish(job, None)
            try:
                version = job.work(self._progress(job))
            except Cancelled as exc:
                self._end(job, CANCELLED, str(exc))
            except HeroDBError as exc:
                self._end(job, FAILED, str(exc), exc.grpc_status)
            except Exception as exc:  # noqa: BLE001 - a job must never kill the writer
                log.exception("job %s failed", job.status.job_id)
                self._end(job, FAILED, f"internal error: {type(exc).__name__}: {exc}",
                          "INTERNAL")
            else:
                if job.cancel.is_set():
                    log.info("job %s committed version %d before its cancellation took effect",
                             job.status.job_id, version)
                with self._changed:
                    job.status.version = int(version)
                    self._finish(job, SUCCEEDED, "")

    def _progress(self, job: _Job) -> Callable[..., None]:
        def report(stage: str, done: int = 0, total: int = 0, message: str = "") -> None:
            if job.cancel.is_set():
                raise Cancelled("the job was cancelled" if not self._closing else
                                "the server shut down before the job finished")
            with self._changed:
                st = next((s for s in job.status.stages if s.stage == stage), None)
                if st is None:
                    st = Stage(stage)
                    job.status.stages.append(st)
                st.done, st.total, st.message = int(done), int(total), str(message or "")
                self._publish(job, replace(st))
        return report

    def _end(self, job: _Job, state: str, error: str, code: str = "") -> None:
        with self._changed:
            self._finish(job, state, error, code)
        log.info("job %s %s: %s", job.status.job_id, state, error)

    def _finish(self, job: _Job, state: str, error: str, code: str = "") -> None:
        job.status.state, job.status.error, job.status.error_code = state, error, code
        job.status.finished_at = time.time()
        self._publish(job, None)

    def _publish(self, job: _Job, stage: Stage | None) -> None:
        """Record an event (caller holds the lock) and wake the watchers."""
        job.events.append(Event(next(self._seq), _snapshot(job.status), stage))
        if len(job.events) > self._max_events:   # keep the first (queued) and the latest
            del job.events[1:len(job.events) - self._max_events + 1]
        self._changed.notify_all()

    def _job(self, job_id: str) -> _Job:
        job = self._jobs.get(job_id)
        if job is None:
            raise NotFound(f"no job {job_id!r}")
        return job

    # -- shutdown ---------------------------------------------------------------------------
    def running(self) -> bool:
        with self._changed:
            return any(j.status.state == RUNNING for j in self._jobs.values())

    def shutdown(self, grace: float) -> None:
        """Cancel queued jobs, give the running one `grace` seconds to finish, then cancel it
        (it stops at its next progress report; nothing half-done is committed)."""
        self._closing = True
        with self._changed:
            for job in self._jobs.values():
                if job.status.state == QUEUED:
                    job.cancel.set()
                    self._finish(job, CANCELLED, "the server shut down before the job started")
        self._queue.put(None)
        self._thread.join(grace)
        if self._thread.is_alive():
            with self._changed:
                for job in self._jobs.values():
                    if job.status.state == RUNNING:
                        log.warning("abandoning job %s at shutdown", job.status.job_id)
                        job.cancel.set()
            self._thread.join(max(grace, 5.0))


def _snapshot(s: JobStatus) -> JobStatus:
    return replace(s, stages=[replace(x) for x in s.stages])
