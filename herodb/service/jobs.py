"""The ingest job queue: one writer thread runs jobs in order while readers are served by the
RPC thread pool (the store never blocks readers on a write).

Cancellation (by a client, or by a shutdown that cannot wait) sets an event that the job's
progress callback checks: the pipeline stops at its next progress report with `Cancelled`
and, as `write_scene` is atomic, nothing of the job is committed.

Every job is recorded in the database (`store.jobs`, see `JobStore`): a server that opens a
database marks the jobs an earlier run left queued or running as `lost` (nothing of them was
committed). The queue is bounded, and a job that ends drops its work (and with it the frames
a client streamed) at once."""
from __future__ import annotations

import itertools
import logging
import queue
import threading
import time
import uuid
from dataclasses import dataclass, field, replace
from typing import Callable

from herodb.errors import Cancelled, HeroDBError, NotFound, ResourceExhausted

log = logging.getLogger(__name__)

QUEUED, RUNNING, SUCCEEDED, FAILED, CANCELLED, LOST = (
    "queued", "running", "succeeded", "failed", "cancelled", "lost")
FINAL = (SUCCEEDED, FAILED, CANCELLED, LOST)
STATES = (QUEUED, RUNNING, *FINAL)
DEFAULT_MAX_QUEUED = 16          # jobs waiting for the writer; more are refused
KEEP_FINISHED = 256              # ended jobs kept in memory (all stay in the database)
KEEP_EVENTS_FINISHED = 64        # events an ended job keeps for late watchers
LOST_ERROR = "the server stopped before the job finished; nothing of it was committed"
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


_COLUMNS = ("job_id", "kind", "scene", "state", "version", "error", "error_code", "frames",
            "created_at", "started_at", "finished_at")


class JobStore:
    """Job records in `store.jobs` of the database (one row a job, rewritten on each state
    change; progress stages are not persisted)."""

    def __init__(self, db) -> None:
        self._cur = db.cursor()
        self._lock = threading.Lock()
        self.read_only = bool(getattr(db, "read_only", False))
        if self.read_only:   # no writer holds the database: unfinished jobs are lost
            return
        with self._lock:
            self._cur.execute(
                "CREATE TABLE IF NOT EXISTS store.jobs (job_id VARCHAR PRIMARY KEY, "
                "kind VARCHAR NOT NULL, scene VARCHAR NOT NULL, state VARCHAR NOT NULL, "
                "version INTEGER NOT NULL, error VARCHAR NOT NULL, error_code VARCHAR NOT NULL,"
                " frames BIGINT NOT NULL, created_at DOUBLE NOT NULL, started_at DOUBLE, "
                "finished_at DOUBLE)")
            lost = self._cur.execute(
                "UPDATE store.jobs SET state = ?, error = ?, finished_at = ? WHERE state IN "
                "(?, ?) RETURNING job_id", [LOST, LOST_ERROR, time.time(), QUEUED, RUNNING]
            ).fetchall()
        if lost:
            log.warning("%d job(s) of an earlier server run were left unfinished: marked lost",
                        len(lost))

    def save(self, s: JobStatus) -> None:
        row = [getattr(s, c) for c in _COLUMNS]
        with self._lock:
            self._cur.execute(f"INSERT OR REPLACE INTO store.jobs ({', '.join(_COLUMNS)}) "
                              f"VALUES ({', '.join('?' * len(_COLUMNS))})", row)

    def get(self, job_id: str) -> JobStatus | None:
        found = self.list(job_id=job_id, limit=1)
        return found[0] if found else None

    def list(self, state: str | None = None, scene: str | None = None, limit: int = 100,
             job_id: str | None = None) -> list[JobStatus]:
        where, args = [], []
        for column, value in (("state", state), ("scene", scene), ("job_id", job_id)):
            if value:
                where.append(f"{column} = ?")
                args.append(value)
        cond = f"WHERE {' AND '.join(where)}" if where else ""
        with self._lock:
            if self.read_only and not self._cur.execute(
                    "SELECT count(*) FROM duckdb_tables() WHERE schema_name = 'store' AND "
                    "table_name = 'jobs'").fetchall()[0][0]:
                return []
            rows = self._cur.execute(f"SELECT {', '.join(_COLUMNS)} FROM store.jobs {cond} "
                                     f"ORDER BY created_at DESC LIMIT {int(limit)}", args
                                     ).fetchall()
        jobs = [JobStatus(**dict(zip(_COLUMNS, r))) for r in rows]
        if self.read_only:
            for j in jobs:
                if j.state in (QUEUED, RUNNING):
                    j.state, j.error = LOST, LOST_ERROR
        return jobs


class JobQueue:
    def __init__(self, store: JobStore | None = None, max_events: int = 10_000,
                 max_queued: int = DEFAULT_MAX_QUEUED) -> None:
        self._jobs: dict[str, _Job] = {}
        self._queue: queue.Queue[_Job | None] = queue.Queue()
        self._changed = threading.Condition()
        self._seq = itertools.count(1)
        self._max_events, self._max_queued = max_events, max_queued
        self._store = store
        self._closing = False
        self._thread = threading.Thread(target=self._run, name="herodb-writer", daemon=True)
        self._thread.start()

    # -- client side ------------------------------------------------------------------------
    def submit(self, kind: str, scene: str, work: Work, frames: int = 0) -> JobStatus:
        if self._closing:
            raise Cancelled("the server is shutting down and accepts no new jobs")
        job = _Job(JobStatus(uuid.uuid4().hex, kind, scene, frames=frames), work)
        with self._changed:
            queued = sum(j.status.state == QUEUED for j in self._jobs.values())
            if queued >= self._max_queued:
                raise ResourceExhausted(f"{queued} ingest jobs are already waiting (the "
                                        f"server's limit); try again when one has finished")
            self._jobs[job.status.job_id] = job
            self._publish(job, None)
            self._save(job)
        self._queue.put(job)
        log.info("job %s queued: %s ingest into scene %r", job.status.job_id, kind, scene)
        return self.get(job.status.job_id)

    def get_all(self) -> list[JobStatus]:
        with self._changed:
            return [_snapshot(j.status) for j in self._jobs.values()]

    def get(self, job_id: str) -> JobStatus:
        with self._changed:
            job = self._jobs.get(job_id)
            if job is not None:
                return _snapshot(job.status)
        stored = self._store.get(job_id) if self._store is not None else None
        if stored is None:
            raise NotFound(f"no job {job_id!r}")
        return stored

    def list(self, state: str | None = None, scene: str | None = None, limit: int = 100
             ) -> list[JobStatus]:
        """Jobs newest first: those of this run as they are now, then earlier ones."""
        with self._changed:
            live = {j.status.job_id: _snapshot(j.status) for j in self._jobs.values()}
        stored = self._store.list(state, scene, limit) if self._store is not None else []
        merged = {s.job_id: s for s in stored} | {
            k: v for k, v in live.items()
            if (not state or v.state == state) and (not scene or v.scene == scene)}
        return sorted(merged.values(), key=lambda s: s.created_at, reverse=True)[:limit]

    def cancel(self, job_id: str) -> JobStatus:
        with self._changed:
            job = self._jobs.get(job_id)
            if job is None:   # an ended job of an earlier run (or NotFound)
                return self.get(job_id)
            if job.status.state not in FINAL:
                job.cancel.set()
                if job.status.state == QUEUED:
                    self._finish(job, CANCELLED, "cancelled before it started")
        return self.get(job_id)

    def watch(self, job_id: str, active: Callable[[], bool] = lambda: True,
              poll: float = 0.5):
        """Yield every event of the job from its start until it ends (or `active()` fails)."""
        with self._changed:
            known = job_id in self._jobs
        if not known:   # a job of an earlier run (or one no longer in memory): its record
            yield Event(0, self.get(job_id), None)
            return
        seen = 0        # the seq of the last event yielded
        while True:
            with self._changed:
                job = self._job(job_id)
                while (not job.events or job.events[-1].seq <= seen) and \
                        job.status.state not in FINAL and active():
                    self._changed.wait(poll)
                fresh = [e for e in job.events if e.seq > seen]
                seen = job.events[-1].seq if job.events else seen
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
                self._save(job)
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
        """End a job (caller holds the lock): record it, free its work (streamed frames)."""
        job.status.state, job.status.error, job.status.error_code = state, error, code
        job.status.finished_at = time.time()
        job.work = None
        self._publish(job, None)
        del job.events[1:-KEEP_EVENTS_FINISHED]
        self._save(job)
        ended = [j for j in self._jobs.values() if j.status.state in FINAL]
        for old in ended[:max(0, len(ended) - KEEP_FINISHED)]:
            del self._jobs[old.status.job_id]

    def _save(self, job: _Job) -> None:
        if self._store is not None:
            try:
                self._store.save(job.status)
            except Exception:  # noqa: BLE001 - a record failing must not lose the job
                log.exception("could not record job %s", job.status.job_id)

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
        if self._thread.is_alive():    # its record stays 'running': the next start says 'lost'
            self._store = None


def _snapshot(s: JobStatus) -> JobStatus:
    return replace(s, stages=[replace(x) for x in s.stages])
