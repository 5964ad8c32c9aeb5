"""herodb ingest: build a scene graph from a capture, point cloud or generated house and commit it
as the next version of a scene."""
from __future__ import annotations

import time

from herodb.commands._common import add_db_argument, open_db
from herodb.errors import InvalidArgument
from herodb.output import FORMATS, render

NAME = "ingest"
HELP = "ingest a source (RGB-D capture, point cloud, synthetic:...) into a scene"


def add_arguments(parser) -> None:
    parser.add_argument("source", help="source path, or synthetic:seed=N,rooms=N,...")
    add_db_argument(parser)
    parser.add_argument("--scene", required=True, help="scene name (a new version if it exists)")
    parser.add_argument("--format", action="append", default=[], metavar="F",
                        help="source format (7scenes, tum, scannet, scannet-pointcloud, open3d, "
                             "manifest, pointcloud, synthetic; default: from the layout) and/or "
                             f"output format ({', '.join(FORMATS)}); may be given twice")
    parser.add_argument("--config", metavar="FILE", help="TOML or JSON config, one table per stage")
    parser.add_argument("--set", action="append", default=[], metavar="STAGE.PARAM=VALUE",
                        help="override one config value (repeatable)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def split_formats(values: list[str]) -> tuple[str | None, str]:
    """(source format, output format) from the --format values (their names never overlap)."""
    source = [v for v in values if v not in FORMATS]
    output = [v for v in values if v in FORMATS]
    if len(source) > 1 or len(output) > 1:
        raise InvalidArgument(f"--format given {values}: at most one source and one output format",
                              field="format")
    return (source[0] if source else None), (output[0] if output else "table")


class ProgressBars:
    """One tqdm bar per stage, closed when the stage reports done == total."""

    def __init__(self, enabled: bool) -> None:
        self.enabled, self.bars, self.current = enabled, {}, None

    def __call__(self, stage: str, done: int, total: int, message: str) -> None:
        if not self.enabled:
            return
        from tqdm import tqdm

        bar = self.bars.get(stage)
        if bar is None:
            bar = self.bars[stage] = tqdm(total=total, desc=f"{stage:>10}", unit="",
                                          leave=True, dynamic_ncols=True)
        if bar.total != total:
            bar.total = total
        bar.n = done
        bar.set_postfix_str(message[:40], refresh=False)
        bar.refresh()
        if done >= total:
            bar.close()

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()


def run(args) -> int:
    from ingest.api import ingest
    from ingest.config import load_config

    source_format, output = split_formats(args.format)
    cfg = load_config(args.config, args.set)
    bars = ProgressBars(not args.no_progress and output == "table")
    t0 = time.perf_counter()
    with open_db(args) as db:
        try:
            version = ingest(db, args.source, args.scene, format=source_format, config=cfg,
                             progress=bars)
        finally:
            bars.close()
        stats = db.scene(args.scene, version).stats
    summary = {"scene": args.scene, "version": version, "seconds": round(time.perf_counter() - t0, 1),
               **stats.get("counts", {}), "verifier_calls": stats.get("verifier_calls"),
               "oracle_labels": stats.get("oracle_labels"), "embedder": stats.get("embedder")}
    print(render(summary if output != "table" else [summary], output))
    return 0
