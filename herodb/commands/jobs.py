"""herodb jobs: list ingest jobs (a server's with --server, or those recorded in a database)."""
from __future__ import annotations

from herodb.commands._common import add_backend_arguments, emit, open_connection
from herodb.connection import RemoteConnection

NAME = "jobs"
HELP = "list ingest jobs, newest first (remote with --server, recorded ones with --db)"
STATES = ("queued", "running", "succeeded", "failed", "cancelled", "lost")


def add_arguments(parser) -> None:
    parser.add_argument("--state", choices=STATES, help="only jobs in this state")
    parser.add_argument("--scene", help="only jobs of this scene")
    parser.add_argument("--limit", type=int, default=100, help="at most this many (1..1000)")
    add_backend_arguments(parser)


def run(args) -> int:
    from herodb.errors import InvalidArgument
    if not 1 <= args.limit <= 1000:
        raise InvalidArgument("--limit must be between 1 and 1000", field="limit")
    with open_connection(args) as conn:
        if isinstance(conn, RemoteConnection):
            jobs = [_row(j.job_id, j.kind.replace("ingest_", ""), j.scene, j.state, j.version,
                         j.error, j.frames, j.created_at, j.finished_at)
                    for j in conn.list_jobs(state=args.state, scene=args.scene,
                                            limit=args.limit)]
        else:
            jobs = _recorded(conn.db, args)
    emit(jobs, args)
    return 0


def _recorded(db, args) -> list[dict]:
    """Jobs recorded in a database opened read-only: no server holds it, so one left queued
    or running is lost (a server marks it so when it next opens the database)."""
    from datetime import datetime, timezone

    from herodb.service.jobs import JobStore

    def when(t: float | None):
        return datetime.fromtimestamp(t, timezone.utc) if t is not None else None

    return [_row(s.job_id, s.kind, s.scene, s.state, s.version, s.error, s.frames,
                 when(s.created_at), when(s.finished_at))
            for s in JobStore(db).list(args.state, args.scene, args.limit)]


def _row(job_id, kind, scene, state, version, error, frames, created, finished) -> dict:
    return {"job_id": job_id, "kind": kind, "scene": scene, "state": state,
            "version": version or None, "frames": frames, "created_at": created,
            "finished_at": finished, "error": error}
