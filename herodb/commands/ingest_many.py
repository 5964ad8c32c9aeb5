"""herodb ingest-many: build every capture of a manifest (on Ray workers, or one after another in
this process) and commit each one as a scene; scenes already committed from the same source and
config are skipped."""
from __future__ import annotations

import sys
import time

from herodb.commands._common import add_db_argument, open_db
from herodb.output import add_format_argument, render

NAME = "ingest-many"
HELP = "ingest the captures of a manifest (JSON or CSV: path,scene,source_format) into scenes"


def add_arguments(parser) -> None:
    parser.add_argument("manifest", metavar="MANIFEST",
                        help="JSON list or CSV with columns path,scene,source_format "
                             "(+ optional stage.param config columns)")
    add_db_argument(parser)
    parser.add_argument("--ray", metavar="ADDRESS|local", default=None,
                        help="build on Ray: 'local' starts one on this machine, else a cluster "
                             "address (host:port or auto); default: in this process")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="captures built at once (with --ray; default: the cluster's CPUs, "
                             "2 for local)")
    parser.add_argument("--retries", type=int, default=2, metavar="N",
                        help="extra tries of a capture whose build crashed (default 2)")
    parser.add_argument("--no-progress", action="store_true", help="no progress lines")
    add_format_argument(parser)


def run(args) -> int:
    from ingest.fleet import read_manifest, run_manifest

    captures = read_manifest(args.manifest)
    t0 = time.perf_counter()
    bar = _TotalBar(len(captures), enabled=not args.no_progress)
    try:
        with open_db(args, create=True) as db:
            outcomes = run_manifest(db, captures, ray_address=args.ray, workers=args.workers,
                                    retries=args.retries, report=bar)
    finally:
        bar.close()
    rows = [{"scene": o.scene, "status": o.status, "version": o.version, "attempts": o.attempts,
             "build_s": round(o.build_s, 1), "commit_s": round(o.commit_s, 2), "error": o.error}
            for o in outcomes]
    print(render(rows, args.format))
    counts = {s: sum(o.status == s for o in outcomes) for s in ("committed", "skipped", "failed")}
    print(f"{len(outcomes)} captures in {time.perf_counter() - t0:.1f} s: "
          + ", ".join(f"{n} {s}" for s, n in counts.items()), file=sys.stderr)
    return 1 if counts["failed"] else 0


class _TotalBar:
    """One line per finished scene (stderr) under a total bar."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.bar = None
        if enabled:
            from tqdm import tqdm
            self.bar = tqdm(total=total, desc="captures", unit="scene", file=sys.stderr,
                            dynamic_ncols=True)

    def __call__(self, outcome, done: int, total: int) -> None:
        if self.bar is None:
            return
        detail = {"committed": f"version {outcome.version}, built in {outcome.build_s:.1f} s, "
                               f"committed in {outcome.commit_s:.2f} s",
                  "skipped": f"version {outcome.version} has the same source and config",
                  "failed": f"after {outcome.attempts} tries: {outcome.error}"}[outcome.status]
        self.bar.write(f"[{done}/{total}] {outcome.scene}: {outcome.status} ({detail})",
                       file=sys.stderr)
        self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
