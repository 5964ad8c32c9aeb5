"""Scene-source throughput and memory, each against a baseline measured in the same run.

    .venv/bin/python bench/sources.py [--passes 3]

Reading: frames/s of `open_source(7scenes-redkitchen).frames()` (decode colour and depth, read,
check and normalise the pose, skip policy) against a raw PIL + numpy read of the same files
(colour decode, depth decode and /1000, np.loadtxt of the pose) with nothing else. Passes
alternate between the two so machine noise hits both alike; the best pass of each is reported.
Peak memory is the tracemalloc peak (numpy and Python allocations) while streaming every frame
once without keeping it, so it shows whether the reader holds more than a frame at a time.

Each measurement is a function returning a dict; `main` runs them and prints the table, so other
measurements (rendering generated houses) can be added beside them.
"""
from __future__ import annotations

import argparse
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--passes", type=int, default=3)
    args = parser.parse_args()
    r = reading_7scenes(args.passes)
    print(f"7-Scenes redkitchen, {r['frames']} frames of 640 x 480, best of {args.passes} passes")
    print(f"  {'':28s} {'frames/s':>9s} {'peak MiB':>9s}")
    print(f"  {'open_source(...).frames()':28s} {r['herodb_fps']:9.1f} {r['herodb_peak_mb']:9.1f}")
    print(f"  {'baseline: raw PIL + numpy':28s} {r['raw_fps']:9.1f} {r['raw_peak_mb']:9.1f}")
    print(f"  ratio reader / baseline: {r['herodb_fps'] / r['raw_fps']:.2f}x throughput, "
          f"{r['herodb_peak_mb'] / r['raw_peak_mb']:.2f}x peak memory")
    print(f"  process max RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")


if __name__ == "__main__":
    main()
