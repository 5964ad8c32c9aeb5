"""Ingest benchmark: time and peak traced memory per pipeline stage, frames/s end to end, for a
generated 6-room house and for real 7-Scenes frames.

The ingest turns a posed RGB-D capture into a scene graph. 7-Scenes is a capture on disk: its
ingest includes decoding the images. The generated house has none: it is rendered frame by frame
(a ray caster), so its frames are rendered into an in-memory capture first (`RenderedCapture`,
decoded frames, labels included) and the ingest is timed on that capture; the house's frames/s
are reported both without and with the rendering.

Baselines (same process, same source): reading the frames alone (rendering the house, decoding
7-Scenes images); the ratio says how much the pipeline costs beyond producing its input. And for
the fusion stage, Open3D's own VoxelBlockGrid TSDF integration of the same decoded frames at the
same voxel size, full resolution, CPU, then its point-cloud extraction (Open3D integrates on
every core); HeroDB's `fuse` runs on the same decoded frames (and, within the pipeline, decodes
them itself, one frame ahead), computing frames' parts and views on two threads. The comparison alternates the three
(`--fusion-reps`, default 3) and reports medians and the median of the per-rep ratios.
Peak memory is tracemalloc's per-stage peak (numpy buffers included), which slows the run
somewhat; `--no-memory` times without it. CPU seconds (the process's, all threads) are
reported beside wall seconds: on a shared machine they vary far less than wall time. For the
fusion also the calling thread's CPU seconds: on two idle cores, wall time is at least the
larger of that and half the process's CPU.

    python bench/ingest.py [--quick] [--no-memory] [--methods points,tsdf] [--no-fusion]
                           [--json OUT]
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("HF_HUB_OFFLINE", "1")

from ingest.api import build  # noqa: E402
from ingest.sources import open_source  # noqa: E402


def read_only(spec: str | Path, stride: int) -> tuple[float, float, int]:
    """Seconds (wall, CPU of the process) to produce the frames, and their count."""
    src = open_source(spec, stride=stride) if stride > 1 else open_source(spec)
    t0, c0 = time.perf_counter(), time.process_time()
    n = sum(1 for _ in src.frames())
    return time.perf_counter() - t0, time.process_time() - c0, n


def open3d_fusion(frames: list, voxel_size: float) -> tuple[float, float, float, int]:
    """The named baseline: Open3D's VoxelBlockGrid integration of every full-resolution frame,
    then `extract_point_cloud`; seconds (wall, CPU, CPU of the calling thread) and points."""
    import numpy as np
    import open3d as o3d
    import open3d.core as o3c

    t0, c0, m0 = time.perf_counter(), time.process_time(), time.thread_time()
    grid = o3d.t.geometry.VoxelBlockGrid(("tsdf", "weight", "color"),
                                         (o3c.float32, o3c.float32, o3c.float32), ((1), (1), (3)),
                                         voxel_size, 8, 1000, o3c.Device("CPU:0"))
    for f in frames:
        depth = o3d.t.geometry.Image(o3c.Tensor(np.where(f.depth > 0, f.depth, np.float32(0))))
        color = o3d.t.geometry.Image(o3c.Tensor(f.color.astype(np.float32) / np.float32(255)))
        k = o3c.Tensor(np.asarray(f.intrinsics, dtype=np.float64))
        ext = o3c.Tensor(np.linalg.inv(f.pose))
        blocks = grid.compute_unique_block_coordinates(depth, k, ext, 1.0, 6.0)
        grid.integrate(blocks, depth, color, k, k, ext, 1.0, 6.0)
    n = len(grid.extract_point_cloud(3.0).point.positions)
    return time.perf_counter() - t0, time.process_time() - c0, time.thread_time() - m0, n


def fusion_case(name: str, frames: list, reps: int = 3) -> dict:
    """HeroDB's fusion (default config) against Open3D's integration, same decoded frames,
    alternated `reps` times (Open3D, points, tsdf, Open3D, ...): medians of each, and the
    median of the per-rep ratios, so that neither side gets the quieter minutes."""
    import statistics

    from ingest.config import FusionConfig
    from ingest.fusion import fuse

    def timed(method: str):
        t0, c0, m0 = time.perf_counter(), time.process_time(), time.thread_time()
        cloud = fuse(iter(frames), FusionConfig(method=method))
        return ((time.perf_counter() - t0, time.process_time() - c0, time.thread_time() - m0),
                (len(cloud), len(cloud.views)))

    base, ours = [], {"points": [], "tsdf": []}
    for _ in range(reps):
        base.append(open3d_fusion(frames, FusionConfig().voxel_size))
        for method in ours:
            ours[method].append(timed(method))
    med = statistics.median
    base_s, base_cpu, base_main = (med(b[i] for b in base) for i in range(3))
    row = {"case": name, "frames": len(frames), "reps": reps, "open3d_vbg_s": round(base_s, 2),
           "open3d_vbg_cpu_s": round(base_cpu, 2), "open3d_vbg_main_thread_cpu_s":
           round(base_main, 2), "open3d_points": base[-1][3],
           "open3d_vbg_s_reps": [round(b[0], 2) for b in base]}
    for method, runs in ours.items():
        (sec, cpu, main) = (med(t[i] for t, _ in runs) for i in range(3))
        points, views = runs[-1][1]
        row[method] = {"fuse_s": round(sec, 2), "fuse_cpu_s": round(cpu, 2),
                       "main_thread_cpu_s": round(main, 2), "points": points, "views": views,
                       "fuse_s_reps": [round(t[0], 2) for t, _ in runs],
                       "ratio_vs_open3d": round(med(t[0] / b[0] for (t, _), b in zip(runs, base)), 2),
                       "cpu_ratio_vs_open3d": round(med(t[1] / b[1] for (t, _), b in zip(runs, base)), 2),
                       "main_thread_cpu_ratio_vs_open3d":
                           round(med(t[2] / b[2] for (t, _), b in zip(runs, base)), 2)}
    return row


class RenderedCapture:
    """A source's frames, produced once and held decoded: the capture a renderer would write."""

    def __init__(self, source) -> None:
        t0, c0 = time.perf_counter(), time.process_time()
        self._frames = list(source.frames())
        self.render_s, self.render_cpu_s = time.perf_counter() - t0, time.process_time() - c0
        self.format, self.path, self.meta = source.format, source.path, dict(source.meta)
        self.label_names = dict(getattr(source, "label_names", None) or {})
        self.skipped = list(getattr(source, "skipped", []))

    def __len__(self) -> int:
        return len(self._frames)

    def frames(self):
        return iter(self._frames)

    def point_cloud(self):
        from herodb.errors import FailedPrecondition
        raise FailedPrecondition("a rendered capture holds frames only")

    nav_graph = point_cloud


def run_case(name: str, src, memory: bool, method: str) -> dict:
    """The whole ingest of `src` (a source or a `RenderedCapture`), default config but no
    embedder, points or tsdf fusion."""
    rendered = isinstance(src, RenderedCapture)
    warm = _text_model_loaded()
    if memory:
        tracemalloc.start()
    t0, c0 = time.perf_counter(), time.process_time()
    result = build(src, config={"embed": {"embedder": "none"}, "fusion": {"method": method}})
    total, cpu = time.perf_counter() - t0, time.process_time() - c0
    if memory:
        tracemalloc.stop()
    c = result.graph.stats["counts"]
    n = len(src)
    row = {"case": f"{name} (fusion {method})", "frames": n, "ingest_s": round(total, 2),
           "ingest_cpu_s": round(cpu, 2), "frames_per_s": round(n / total, 2),
           "frames_per_cpu_s": round(n / cpu, 2),
           "stages_s": {k: round(v, 2) for k, v in result.timings.items()},
           "stages_cpu_s": {k: round(v, 2) for k, v in result.cpu.items()},
           "stage_peak_mb": {k: round(v / 2 ** 20, 1) for k, v in result.peak_memory.items()},
           "process_peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
           "points": c["points"], "rooms": c["rooms"], "objects": c["objects"],
           "navnodes": c["navnodes"], "interactive": c["interactive_nodes"],
           "verifier_model": "already loaded" if warm else
           "loaded" if _text_model_loaded() else "never loaded"}
    if rendered:
        row.update(render_s=round(src.render_s, 2), render_cpu_s=round(src.render_cpu_s, 2),
                   frames_per_s_with_render=round(n / (total + src.render_s), 2))
    return row


def _text_model_loaded() -> bool:
    from herodb.embed.registry import DEFAULT_TEXT_EMBEDDER, is_loaded
    return is_loaded(DEFAULT_TEXT_EMBEDDER)


def print_case(r: dict) -> None:
    print(f"\n{r['case']}: {r['frames']} frames, {r['points']} points, {r['rooms']} rooms, "
          f"{r['objects']} objects, {r['navnodes']} nav nodes ({r['interactive']} interactive); "
          f"text verifier model: {r['verifier_model']}")
    if "render_s" in r:
        print(f"  frames rendered into a capture first: {r['render_s']} s (CPU "
              f"{r['render_cpu_s']} s); ingest of the capture {r['ingest_s']} s = "
              f"{r['frames_per_s']} frames/s; with the rendering {r['frames_per_s_with_render']} "
              f"frames/s")
    else:
        print(f"  baseline read frames only {r['read_s']} s; ingest {r['ingest_s']} s (decoding "
              f"included) = {r['ratio_vs_read']}x the read; {r['frames_per_s']} frames/s")
    print(f"  CPU {r['ingest_cpu_s']} s (all threads), {r['frames_per_cpu_s']} frames per CPU "
          f"second; process peak RSS so far {r['process_peak_rss_mb']} MB (Open3D's C++ memory "
          "included; the per-stage peaks below are tracemalloc's)")
    print(f"  {'stage':>10} {'seconds':>8} {'CPU s':>8} {'peak MB':>8}")
    for stage, sec in r["stages_s"].items():
        print(f"  {stage:>10} {sec:>8} {r['stages_cpu_s'][stage]:>8} "
              f"{r['stage_peak_mb'].get(stage, '-'):>8}")


def _seven(path: Path, stride: int):
    return open_source(path, stride=stride) if stride > 1 else open_source(path)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="320x240 house frames, fewer 7-Scenes frames")
    p.add_argument("--no-memory", action="store_true", help="no tracemalloc (faster, no peaks)")
    p.add_argument("--methods", default="points,tsdf", help="fusion methods of the whole ingest")
    p.add_argument("--no-fusion", action="store_true", help="skip the fusion-only comparison")
    p.add_argument("--fusion-reps", type=int, default=3,
                   help="alternated repetitions of the fusion comparison (medians reported)")
    p.add_argument("--json", default=None, help="also write the rows here")
    args = p.parse_args()
    seven_stride = 5 if args.quick else 1
    house = "synthetic:seed=1,rooms=6,mode=mixed," + ("stride=8,width=320,height=240" if args.quick
                                                      else "stride=4")
    seven = ROOT / ".." / "shared" / "data" / "7scenes-redkitchen"
    methods = args.methods.split(",")
    capture = RenderedCapture(open_source(house))
    fusion = [] if args.no_fusion else [
        fusion_case("house-6-rooms", list(capture.frames()), args.fusion_reps),
        fusion_case("7scenes-redkitchen", list(_seven(seven, seven_stride).frames()),
                    args.fusion_reps)]
    for r in fusion:
        print(f"fusion {r['case']}: {r['frames']} decoded frames, medians of {r['reps']} "
              f"alternated reps; baseline Open3D VoxelBlockGrid {r['open3d_vbg_s']} s "
              f"{r['open3d_vbg_s_reps']}, {r['open3d_vbg_cpu_s']} CPU s, main thread "
              f"{r['open3d_vbg_main_thread_cpu_s']} CPU s ({r['open3d_points']} points)")
        for method in ("points", "tsdf"):
            m = r[method]
            print(f"  HeroDB fuse, method {method}: {m['fuse_s']} s {m['fuse_s_reps']} "
                  f"({m['points']} points, "
                  f"{m['views']} views) = {m['ratio_vs_open3d']}x the baseline (median of the "
                  f"reps' ratios); CPU "
                  f"{m['fuse_cpu_s']} s = {m['cpu_ratio_vs_open3d']}x; main thread "
                  f"{m['main_thread_cpu_s']} CPU s = {m['main_thread_cpu_ratio_vs_open3d']}x")
    rows = [run_case("house-6-rooms", capture, not args.no_memory, m) for m in methods]
    read_s, read_cpu, _ = read_only(seven, seven_stride)
    for m in methods:
        row = run_case("7scenes-redkitchen", _seven(seven, seven_stride), not args.no_memory, m)
        row.update(read_s=round(read_s, 2), read_cpu_s=round(read_cpu, 2),
                   ratio_vs_read=round(row["ingest_s"] / read_s, 2))
        rows.append(row)
    for r in rows:
        print_case(r)
    if args.json:
        Path(args.json).write_text(json.dumps({"fusion": fusion, "pipeline": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
