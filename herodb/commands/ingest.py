"""herodb ingest: build a scene graph from a capture, point cloud or generated house and commit it
as the next version of a scene (embedded with --db, or by a server with --server, which reads
the source from its own file system)."""
from __future__ import annotations

import sys
import time

from herodb.commands._common import add_backend_arguments, open_connection
from herodb.output import render

NAME = "ingest"
HELP = "ingest a source (RGB-D capture, point cloud, nav graph, synthetic:...) into a scene"
# for --help only (importing the readers takes seconds); a test holds it to ingest.sources
SOURCE_FORMATS = ("7scenes", "manifest", "mp3d-connectivity", "open3d", "pointcloud",
                  "rgbd-frame", "scannet", "scannet-pointcloud", "synthetic", "tum")


def add_arguments(parser) -> None:
    parser.add_argument("source", help="source path, or synthetic:seed=N,rooms=N,...")
    parser.add_argument("--scene", required=True, help="scene name (a new version if it exists)")
    parser.add_argument("--source-format", metavar="F", default=None,
                        help=f"source format ({', '.join(SOURCE_FORMATS)}; default: from the "
                             "layout)")
    parser.add_argument("--config", metavar="FILE", help="TOML or JSON config, one table per stage")
    parser.add_argument("--set", action="append", default=[], metavar="STAGE.PARAM=VALUE",
                        help="override one config value (repeatable)")
    parser.add_argument("--no-progress", action="store_true", help="no progress report")
    add_backend_arguments(parser)


class ProgressBars:
    """Per-stage progress on standard error: one tqdm bar per stage on a terminal, else one
    line per finished stage (a log file gets no carriage returns)."""

    def __init__(self, enabled: bool, stream=None) -> None:
        self.stream = stream or sys.stderr
        self.enabled, self.bars, self.started = enabled, {}, {}
        self.tty = enabled and self.stream.isatty()

    def __call__(self, stage: str, done: int, total: int, message: str) -> None:
        if not self.enabled:
            return
        if not self.tty:
            self._line(stage, done, total, message)
            return
        from tqdm import tqdm

        bar = self.bars.get(stage)
        if bar is None:
            bar = self.bars[stage] = tqdm(total=total, desc=f"{stage:>10}", unit="",
                                          leave=True, dynamic_ncols=True, file=self.stream)
        if bar.total != total:
            bar.total = total
        bar.n = done
        bar.set_postfix_str(message[:40], refresh=False)
        bar.refresh()
        if done >= total:
            bar.close()

    def _line(self, stage: str, done: int, total: int, message: str) -> None:
        start = self.started.setdefault(stage, time.perf_counter())
        if done >= total and self.started.get(stage) is not None:
            print(f"{stage:>10}: {done}/{total} in {time.perf_counter() - start:.1f} s"
                  + (f" ({message})" if message else ""), file=self.stream, flush=True)
            self.started[stage] = None       # once per stage

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()


def run(args) -> int:
    from ingest.config import load_config

    config = load_config(args.config, args.set) if args.config or args.set else None
    bars = ProgressBars(not args.no_progress and args.format == "table")
    t0 = time.perf_counter()
    with open_connection(args, write=True, create=True) as conn:
        try:
            version = conn.ingest(args.source, args.scene, format=args.source_format,
                                  config=config, progress=bars)
        finally:
            bars.close()
        info = next(s for s in conn.scenes() if s.name == args.scene)
    summary = {"scene": args.scene, "version": version,
               "seconds": round(time.perf_counter() - t0, 1), **info.counts}
    print(render(summary if args.format != "table" else [summary], args.format))
    return 0
