"""Ingest benchmark: time and peak traced memory per pipeline stage, frames/s end to end, for a
generated 6-room house and for real 7-Scenes frames.

Baseline (same process, same source): reading the frames alone (rendering the house, decoding
7-Scenes images); the ratio says how much the pipeline costs beyond producing its input.
Peak memory is tracemalloc's per-stage peak (numpy buffers included), which slows the run
somewhat; `--no-memory` times without it.

    python bench/ingest.py [--quick] [--no-memory] [--json OUT]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("HF_HUB_OFFLINE", "1")

from ingest.api import build  # noqa: E402
from ingest.sources import open_source  # noqa: E402


def read_only(spec: str | Path, stride: int) -> tuple[float, int]:
    src = open_source(spec, stride=stride) if stride > 1 else open_source(spec)
    t0 = time.perf_counter()
    n = sum(1 for _ in src.frames())
    return time.perf_counter() - t0, n


def run_case(name: str, spec: str | Path, stride: int, memory: bool) -> dict:
    read_s, n = read_only(spec, stride)
    src = open_source(spec, stride=stride) if stride > 1 else open_source(spec)
    if memory:
        tracemalloc.start()
    t0 = time.perf_counter()
    result = build(src, config={"embed": {"embedder": "none"}})
    total = time.perf_counter() - t0
    if memory:
        tracemalloc.stop()
    c = result.graph.stats["counts"]
    return {"case": name, "frames": n, "read_s": round(read_s, 2), "ingest_s": round(total, 2),
            "ratio_vs_read": round(total / read_s, 2), "frames_per_s": round(n / total, 2),
            "stages_s": {k: round(v, 2) for k, v in result.timings.items()},
            "stage_peak_mb": {k: round(v / 2 ** 20, 1) for k, v in result.peak_memory.items()},
            "points": c["points"], "rooms": c["rooms"], "objects": c["objects"],
            "navnodes": c["navnodes"], "interactive": c["interactive_nodes"]}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="320x240 house frames, fewer 7-Scenes frames")
    p.add_argument("--no-memory", action="store_true", help="no tracemalloc (faster, no peaks)")
    p.add_argument("--json", default=None, help="also write the rows here")
    args = p.parse_args()
    house = "synthetic:seed=1,rooms=6,mode=mixed," + ("stride=8,width=320,height=240" if args.quick
                                                      else "stride=4")
    seven = ROOT / ".." / "shared" / "data" / "7scenes-redkitchen"
    rows = [run_case("house-6-rooms", house, 1, not args.no_memory),
            run_case("7scenes-redkitchen", seven, 5 if args.quick else 1, not args.no_memory)]
    for r in rows:
        print(f"\n{r['case']}: {r['frames']} frames, {r['points']} points, {r['rooms']} rooms, "
              f"{r['objects']} objects, {r['navnodes']} nav nodes ({r['interactive']} interactive)")
        print(f"  baseline read frames only {r['read_s']} s; ingest {r['ingest_s']} s = "
              f"{r['ratio_vs_read']}x the read; {r['frames_per_s']} frames/s end to end")
        print(f"  {'stage':>10} {'seconds':>8} {'peak MB':>8}")
        for stage, sec in r["stages_s"].items():
            print(f"  {stage:>10} {sec:>8} {r['stage_peak_mb'].get(stage, '-'):>8}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
