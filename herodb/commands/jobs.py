"""herodb jobs: list ingest jobs (a server's with --server, or those recorded in a database)."""
from __future__ import annotations

from herodb.commands._common import _where, add_backend_arguments, emit, open_connection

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
    if _where(args)[1] is not None:
        with open_connection(args) as conn:
            jobs = [_row(j.job_id, j.kind.replace("ingest_", ""), j.scene, j.state, j.version,
                         j.error, j.frames, j.created_at, j.finished_at)
                    for j in conn._do("list_jobs", state=args.state, scene=args.scene,
                                      limit=args.limit)]
    else:
        jobs = _recorded(args)
    emit(jobs, args)
    return 0


def _recorded(args) -> list[dict]:
    """Jobs recorded in the database (no server holds it open, so none is still running:
    opening the store marks unfinished ones lost)."""
    from datetime import datetime, timezone

    import herodb
    from herodb.commands._common import database_path
    from herodb.dbdir import require_database
    from herodb.service.jobs import JobStore

    def when(t: float | None):
        return datetime.fromtimestamp(t, timezone.utc) if t is not None else None

    path = database_path(args)
    require_database(path)
    with herodb.open(path) as db:
        return [_row(s.job_id, s.kind, s.scene, s.state, s.version, s.error, s.frames,
                     when(s.created_at), when(s.finished_at))
                for s in JobStore(db).list(args.state, args.scene, args.limit)]


def _row(job_id, kind, scene, state, version, error, frames, created, finished) -> dict:
    return {"job_id": job_id, "kind": kind, "scene": scene, "state": state,
            "version": version or None, "frames": frames, "created_at": created,
            "finished_at": finished, "error": error}
