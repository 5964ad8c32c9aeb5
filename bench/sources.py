"""Scene-source throughput and memory, each against a baseline measured in the same run.

    .venv/bin/python bench/sources.py [--passes 3]

Reading: frames/s of `open_source(7scenes-redkitchen).frames()` (decode colour and depth, read,
check and normalise the pose, skip policy) against a raw PIL + numpy read of the same files
(colour decode, depth decode and /1000, np.loadtxt of the pose) with nothing else. Passes
alternate between the two so machine noise hits both alike; the best pass of each is reported.
Peak memory is the tracemalloc peak (numpy and Python allocations) while streaming every frame
once without keeping it, so it shows whether the reader holds more than a frame at a time.

Rendering: frames/s of `SyntheticSource.frame(i)` on a generated house at 640 x 480 (rays, one
RaycastingScene.cast_rays, shading, depth, labels, instances) against the bare cast_rays call on
the same rays, plus process CPU time per frame (all threads), which a busy shared machine
disturbs less than wall time: with two idle cores, frames/s is at most about 2000 / CPU ms.
Peak memory as above (Open3D's own tensors are not seen by tracemalloc).

Each measurement is a function returning a dict; `main` runs them and prints the table.
"""
from __future__ import annotations

import argparse
import os
import resource
import time
import tracemalloc
from pathlib import Path
from typing import Callable, Iterable

import numpy as np
from PIL import Image

from ingest.sources import open_source

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
SEVEN = DATA / "7scenes-redkitchen"


def herodb_7scenes() -> Iterable:
    return open_source(SEVEN).frames()


def raw_7scenes() -> Iterable:
    """The same files read with PIL and numpy only (the baseline)."""
    for pose in sorted((SEVEN / "frames").glob("*.pose.txt")):
        stem = str(pose)[: -len(".pose.txt")]
        color = np.asarray(Image.open(f"{stem}.color.jpg").convert("RGB"))
        depth = np.asarray(Image.open(f"{stem}.depth.png")).astype(np.float32) / 1000.0
        yield color, depth, np.loadtxt(pose)


def _drain(frames: Callable[[], Iterable]) -> tuple[int, float]:
    t0 = time.perf_counter()
    n = sum(1 for _ in frames())
    return n, time.perf_counter() - t0


def _peak_mb(frames: Callable[[], Iterable]) -> float:
    tracemalloc.start()
    for _ in frames():
        pass
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def reading_7scenes(passes: int = 3) -> dict:
    """frames/s and streaming peak memory of the 7-Scenes reader and of the raw baseline."""
    best = {"herodb": float("inf"), "raw": float("inf")}
    n = 0
    for _ in range(passes):
        for name, fn in (("herodb", herodb_7scenes), ("raw", raw_7scenes)):
            n, seconds = _drain(fn)
            best[name] = min(best[name], seconds)
    return {"frames": n, "herodb_fps": n / best["herodb"], "raw_fps": n / best["raw"],
            "herodb_peak_mb": _peak_mb(herodb_7scenes), "raw_peak_mb": _peak_mb(raw_7scenes)}


def rendering_synthetic(passes: int = 3, frames: int = 40, width: int = 640, height: int = 480) -> dict:
    """frames/s and streaming peak memory of `open_source("synthetic:...").frame(i)` (rays,
    one RaycastingScene.cast_rays call, shading, depth, labels, instances, the Frame) against
    the bare `cast_rays` call on the same rays, prepared beforehand (the baseline)."""
    import open3d as o3d

    src = open_source(f"synthetic:seed=0,rooms=7,mode=mixed,width={width},height={height}")
    picks = np.linspace(0, len(src) - 1, frames).astype(int)
    rays = [o3d.core.Tensor(src.renderer.rays(src.poses[i])) for i in picks]

    def herodb() -> Iterable:
        return (src.frame(int(i)) for i in picks)

    def raw() -> Iterable:
        return (src.renderer.scene.cast_rays(r) for r in rays)

    best = {"herodb": float("inf"), "raw": float("inf")}
    cpu = {"herodb": float("inf"), "raw": float("inf")}
    for _ in range(passes):
        for name, fn in (("herodb", herodb), ("raw", raw)):
            c0 = time.process_time()
            best[name] = min(best[name], _drain(fn)[1])
            cpu[name] = min(cpu[name], time.process_time() - c0)
    return {"frames": frames, "width": width, "height": height, "scan_frames": len(src),
            "triangles": src.renderer._miss, "herodb_fps": frames / best["herodb"],
            "raw_fps": frames / best["raw"], "herodb_cpu_ms": 1000 * cpu["herodb"] / frames,
            "raw_cpu_ms": 1000 * cpu["raw"] / frames, "herodb_peak_mb": _peak_mb(herodb),
            "raw_peak_mb": _peak_mb(raw)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--passes", type=int, default=3)
    parser.add_argument("--only", choices=("reading", "rendering"), default=None)
    args = parser.parse_args()
    if args.only != "rendering":
        _print_reading(args)
    if args.only != "reading":
        _print_rendering(args)
    print(f"  process max RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")


def _print_reading(args) -> None:
    r = reading_7scenes(args.passes)
    print(f"7-Scenes redkitchen, {r['frames']} frames of 640 x 480, best of {args.passes} passes")
    print(f"  {'':28s} {'frames/s':>9s} {'peak MiB':>9s}")
    print(f"  {'open_source(...).frames()':28s} {r['herodb_fps']:9.1f} {r['herodb_peak_mb']:9.1f}")
    print(f"  {'baseline: raw PIL + numpy':28s} {r['raw_fps']:9.1f} {r['raw_peak_mb']:9.1f}")
    print(f"  ratio reader / baseline: {r['herodb_fps'] / r['raw_fps']:.2f}x throughput, "
          f"{r['herodb_peak_mb'] / r['raw_peak_mb']:.2f}x peak memory")


def _print_rendering(args) -> None:
    g = rendering_synthetic(args.passes)
    print(f"synthetic house (seed 0, 7 rooms, {g['triangles']} triangles), {g['frames']} of its "
          f"{g['scan_frames']} scan frames at {g['width']} x {g['height']}, best of {args.passes} passes, "
          f"{len(os.sched_getaffinity(0))} cores")
    print(f"  {'':28s} {'frames/s':>9s} {'CPU ms/frame':>12s} {'peak MiB':>9s}")
    print(f"  {'SyntheticSource.frame(i)':28s} {g['herodb_fps']:9.1f} {g['herodb_cpu_ms']:12.1f} "
          f"{g['herodb_peak_mb']:9.1f}")
    print(f"  {'baseline: bare cast_rays':28s} {g['raw_fps']:9.1f} {g['raw_cpu_ms']:12.1f} "
          f"{g['raw_peak_mb']:9.1f}")
    print(f"  ratio renderer / baseline: {g['herodb_fps'] / g['raw_fps']:.2f}x throughput; "
          f"load average {os.getloadavg()[0]:.1f} while measuring")


if __name__ == "__main__":
    main()
