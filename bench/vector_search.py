"""Vector search latency through `herodb.vectors.VectorIndex.search` against the same query
issued as a raw LanceDB call (same table, same filter, same k), in one process run.

    .venv/bin/python bench/vector_search.py [--rows 50000] [--dim 512] [--queries 200]

Queries alternate between the two paths so machine noise hits both alike; the ratio of
medians (p50) is the overhead HeroDB adds (validation, typed filter building, consistency
check, result shaping). `bench/store.py` can call `run()` for its vector part.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import lancedb
import numpy as np
import pyarrow as pa

from herodb.vectors import REFINE_FACTOR, VectorIndex

MODEL = "bench:vectors"


def _rows(n: int, dim: int, rng: np.random.Generator) -> pa.Table:
    vectors = rng.normal(size=(n, dim)).astype(np.float32)
    vectors /= np.linalg.norm(vectors, axis=1, keepdims=True)
    layers = np.array(["object", "room", "navnode", "frame"])[rng.integers(0, 4, n)]
    return pa.table({
        "scene_id": np.ones(n, np.int64), "version": np.ones(n, np.int64),
        "layer": layers.tolist(), "node_id": np.arange(n, dtype=np.int64),
        "floor_id": rng.integers(0, 3, n), "room_id": rng.integers(0, 40, n),
        "label": ["chair"] * n, "text": ["a chair"] * n,
        "vector": pa.FixedSizeListArray.from_arrays(pa.array(vectors.ravel()), dim)})


def _pct(samples: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(samples) * 1e3, q))


def run(rows: int = 50_000, dim: int = 512, queries: int = 200, k: int = 10,
        ann_min_rows: int | None = None) -> dict:
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "vectors"
        index = VectorIndex(root, **({} if ann_min_rows is None else
                                     {"ann_min_rows": ann_min_rows}))
        for start in range(0, rows, 10_000):
            index.add(MODEL, dim, _rows(min(10_000, rows - start), dim, rng))
        t0 = time.perf_counter()
        index.optimize()
        build_s = time.perf_counter() - t0
        raw = lancedb.connect(root).open_table(index.spaces()[0]["table"])
        ann = any("vector" in i.columns for i in raw.list_indices())
        columns = ["node_id", "layer", "floor_id", "room_id", "label", "_distance"]
        cases = {"scene+version": ({}, "scene_id = 1 AND version = 1"),
                 "+layer+room": ({"layer": "object", "room_id": 7},
                                 "scene_id = 1 AND version = 1 AND layer = 'object' "
                                 "AND room_id = 7")}
        report = {"rows": rows, "dim": dim, "queries": queries, "k": k, "ann": ann,
                  "optimize_s": build_s}
        for name, (filters, where) in cases.items():
            ours, theirs, recall = [], [], []
            qs = rng.normal(size=(queries + 10, dim)).astype(np.float32)
            for i, q in enumerate(qs):
                t0 = time.perf_counter()
                a = index.search(MODEL, q, scene_id=1, version=1, k=k, **filters)
                t1 = time.perf_counter()
                query = (raw.search(q).distance_type("cosine").where(where, prefilter=True)
                         .limit(k).select(columns))
                b = (query.refine_factor(REFINE_FACTOR) if ann else query).to_arrow()
                t2 = time.perf_counter()
                exact = (raw.search(q).distance_type("cosine").where(where, prefilter=True)
                         .limit(k).select(columns).bypass_vector_index().to_arrow())
                recall.append(len(set(a["node_id"].to_pylist())
                                  & set(exact["node_id"].to_pylist())) / max(1, exact.num_rows))
                if a["node_id"].to_pylist() != b["node_id"].to_pylist():
                    raise AssertionError(f"{name}: HeroDB and raw LanceDB disagree")
                if i >= 10:  # warm-up excluded
                    ours.append(t1 - t0)
                    theirs.append(t2 - t1)
            report[name] = {"herodb_p50_ms": _pct(ours, 50), "herodb_p99_ms": _pct(ours, 99),
                            "raw_p50_ms": _pct(theirs, 50), "raw_p99_ms": _pct(theirs, 99),
                            "overhead_p50": _pct(ours, 50) / _pct(theirs, 50),
                            "recall": float(np.mean(recall))}
    return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=50_000)
    parser.add_argument("--dim", type=int, default=512)
    parser.add_argument("--queries", type=int, default=200)
    parser.add_argument("--ann-min-rows", type=int, default=None,
                        help="override herodb.vectors.ANN_MIN_ROWS (IVF-PQ from this size)")
    args = parser.parse_args()
    report = run(args.rows, args.dim, args.queries, ann_min_rows=args.ann_min_rows)
    print(f"vector search, {report['rows']} rows x {report['dim']}-d, k={report['k']}, "
          f"{'IVF-PQ' if report['ann'] else 'exact'} (optimize {report['optimize_s']:.1f} s), "
          f"{report['queries']} queries per path (baseline: raw LanceDB, same table+filter)")
    for name in ("scene+version", "+layer+room"):
        r = report[name]
        print(f"  {name:14s} herodb p50 {r['herodb_p50_ms']:.2f} ms p99 {r['herodb_p99_ms']:.2f}"
              f" ms | raw p50 {r['raw_p50_ms']:.2f} ms p99 {r['raw_p99_ms']:.2f} ms | "
              f"overhead {r['overhead_p50']:.2f}x | recall@{report['k']} {r['recall']:.3f}")


if __name__ == "__main__":
    main()
