"""Vector search over many scenes: HeroDB's ANN path (`VectorIndex.search_versions`, what
`herodb.catalog.search_scenes` calls) against exact search in the same run.

    python bench/vector_search.py [--rows 200000] [--scenes 1000] [--dim 384]
                                  [--data clustered|random] [--queries 200] [--json OUT]

Every scene holds rows/scenes nodes at version 1; every 10th scene also has a version 2 that
replaced a fifth of its rows (the replaced rows stay in the table, closed), so the filters have
real work. `clustered` vectors are drawn around 2,000 centres (the same kinds of objects across
buildings, as text/image embeddings are); `random` ones uniformly on the sphere (no
neighbourhoods: the worst case for any ANN index). Reported: the build time of the index
(`optimize()`: scalar, full-text and vector indexes), then per case recall@10 against exact
cosine top-10 over the rows each query may see (numpy) and p50/p99 latency of HeroDB's
call and of LanceDB's exact search (same table, same filter, `bypass_vector_index`), each
in a block of its own (a 0.3 s exact scan between two ANN calls evicts what they cache). The last case is how `search_scenes` serves a few named
scenes (at most `FEW_SCENES`): each version's matrix in memory, cached (warm after the first
query), merged.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pyarrow as pa

from herodb.catalog import FEW_SCENES, _search_each
from herodb.derived import DerivedCache
from herodb.schema import OPEN
from herodb.vectors import LAYERS, VectorIndex

MODEL = "bench:vectors"
CENTRES = 2000


def _vectors(n: int, dim: int, data: str, rng: np.random.Generator) -> np.ndarray:
    if data == "random":
        v = rng.normal(size=(n, dim))
    else:
        centres = np.random.default_rng(1).normal(size=(CENTRES, dim))
        v = centres[rng.integers(0, CENTRES, n)] + 0.8 * rng.normal(size=(n, dim))
    v = v.astype(np.float32)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _store(rows: int, scenes: int, dim: int, data: str, rng: np.random.Generator) -> dict:
    """Rows of every scene as the store writes them: (scene, version, range, layer, vector)."""
    per = rows // scenes
    sid = np.repeat(np.arange(1, scenes + 1), per)
    node = np.tile(np.arange(per), scenes)
    version = np.ones(sid.size, np.int64)
    to_version = np.full(sid.size, OPEN, np.int64)
    replaced = (sid % 10 == 0) & (node % 5 == 0)          # closed by version 2
    to_version[replaced] = 2
    n2 = int(replaced.sum())
    sid = np.concatenate([sid, sid[replaced]])
    node = np.concatenate([node, node[replaced]])
    version = np.concatenate([version, np.full(n2, 2)])
    to_version = np.concatenate([to_version, np.full(n2, OPEN)])
    layers = np.asarray(LAYERS, object)[node % len(LAYERS)]
    return {"scene_id": sid, "node_id": node, "version": version, "to_version": to_version,
            "layer": layers, "vector": _vectors(sid.size, dim, data, rng)}


def _table(s: dict, lo: int, hi: int) -> pa.Table:
    dim = s["vector"].shape[1]
    n = hi - lo
    return pa.table({
        "scene_id": s["scene_id"][lo:hi], "version": s["version"][lo:hi],
        "layer": s["layer"][lo:hi].tolist(), "node_id": s["node_id"][lo:hi],
        "floor_id": np.zeros(n, np.int64), "room_id": np.zeros(n, np.int64),
        "label": ["thing"] * n, "text": ["a thing"] * n,
        "vector": pa.FixedSizeListArray.from_arrays(pa.array(s["vector"][lo:hi].ravel()), dim),
        "to_version": s["to_version"][lo:hi]})


def _pct(samples: list[float], q: float) -> float:
    return round(float(np.percentile(np.asarray(samples) * 1e3, q)), 2)


def run(rows: int = 200_000, scenes: int = 1000, dim: int = 384, data: str = "clustered",
        queries: int = 200, k: int = 10) -> dict:
    rng = np.random.default_rng(0)
    s = _store(rows, scenes, dim, data, rng)
    versions = {sid: (2 if sid % 10 == 0 else 1) for sid in range(1, scenes + 1)}
    subset = {sid: versions[sid] for sid in range(1, scenes + 1, 20)}     # 1 scene in 20
    few = {sid: versions[sid] for sid in list(range(5, scenes + 1, scenes // FEW_SCENES))[:FEW_SCENES]}
    current = (s["to_version"] == OPEN)
    cases = {
        "all scenes": ({}, current, "to_version = {OPEN}"),
        "all scenes, layer=object": ({"layer": "object"}, current & (s["layer"] == "object"),
                                     "to_version = {OPEN} AND layer = 'object'"),
        f"{len(subset)} scenes (index)": ({"versions": subset},
                                          current & np.isin(s["scene_id"], list(subset)),
                                          "to_version = {OPEN} AND scene_id IN ("
                                          + ", ".join(map(str, subset)) + ")"),
        f"{len(few)} scenes (one by one)": ({"versions": few, "each": True},
                                            current & np.isin(s["scene_id"], list(few)),
                                            "to_version = {OPEN} AND scene_id IN ("
                                            + ", ".join(map(str, few)) + ")"),
    }
    with tempfile.TemporaryDirectory() as tmp:
        index = VectorIndex(Path(tmp) / "vectors")
        db = SimpleNamespace(vectors=index, derived=DerivedCache())   # what catalog reads
        n = s["scene_id"].size
        for lo in range(0, n, 50_000):
            index.add(MODEL, dim, _table(s, lo, min(n, lo + 50_000)))
        t0 = time.perf_counter()
        index.optimize()
        build_s = time.perf_counter() - t0
        table = index._space(MODEL)
        kinds = [i.index_type for i in table.list_indices() if "vector" in i.columns]
        report = {"rows": n, "current_rows": int(current.sum()), "scenes": scenes, "dim": dim,
                  "data": data, "k": k, "queries": queries, "index": kinds,
                  "optimize_s": round(build_s, 1), "cases": {}}
        qs = _vectors(queries + 10, dim, data, rng)
        for name, (args, visible, where) in cases.items():
            where = where.format(OPEN=OPEN)
            rows_visible = np.flatnonzero(visible)
            matrix = s["vector"][rows_visible]
            ours, exact_t, recall, found = [], [], [], []
            for i, q in enumerate(qs):         # HeroDB's calls in a block, then the exact ones
                t0 = time.perf_counter()
                if args.get("each"):      # search_scenes(scenes=<a few>): cached matrices
                    got = _search_each(db, MODEL, q, [{"scene_id": sid, "version": v} for
                                                      sid, v in args["versions"].items()], k, None)
                else:
                    got = index.search_versions(MODEL, q, args.get("versions", versions), k=k,
                                                layer=args.get("layer"),
                                                all_scenes="versions" not in args)
                if i >= 10:                    # warm-up excluded
                    ours.append(time.perf_counter() - t0)
                found.append(got)
            for q, got in zip(qs, found):      # recall after timing (a 300 MB matrix product
                scores = matrix @ q            # between two calls evicts their caches)
                best = rows_visible[np.argsort(-scores, kind="stable")[:k]]
                truth = set(zip(s["scene_id"][best].tolist(), s["node_id"][best].tolist()))
                hits = set(zip(got["scene_id"].to_pylist(), got["node_id"].to_pylist()))
                recall.append(len(truth & hits) / k)
            for i, q in enumerate(qs):
                t0 = time.perf_counter()
                (table.search(q).distance_type("cosine").where(where, prefilter=True).limit(k)
                 .select(["scene_id", "node_id", "_distance"]).bypass_vector_index().to_arrow())
                if i >= 10:
                    exact_t.append(time.perf_counter() - t0)
            report["cases"][name] = {
                "recall_at_10": round(float(np.mean(recall)), 4),
                "herodb_p50_ms": _pct(ours, 50), "herodb_p99_ms": _pct(ours, 99),
                "exact_p50_ms": _pct(exact_t, 50), "exact_p99_ms": _pct(exact_t, 99),
                "speedup_p50": round(_pct(exact_t, 50) / _pct(ours, 50), 2)}
    return report


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=200_000)
    parser.add_argument("--scenes", type=int, default=1000)
    parser.add_argument("--dim", type=int, default=384)
    parser.add_argument("--data", choices=("clustered", "random"), default="clustered")
    parser.add_argument("--queries", type=int, default=200)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    r = run(args.rows, args.scenes, args.dim, args.data, args.queries)
    print(f"{r['rows']} vectors ({r['current_rows']} current) x {r['dim']}-d over {r['scenes']} "
          f"scenes, {r['data']}; index {r['index'] or 'none (exact)'} built by optimize() in "
          f"{r['optimize_s']} s; {r['queries']} queries a case, k={r['k']}")
    for name, c in r["cases"].items():
        print(f"  {name:28s} recall@10 {c['recall_at_10']:.3f} | herodb p50 {c['herodb_p50_ms']}"
              f" ms p99 {c['herodb_p99_ms']} ms | exact p50 {c['exact_p50_ms']} ms p99 "
              f"{c['exact_p99_ms']} ms | {c['speedup_p50']}x")
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
