"""Store benchmark: write throughput for a large scene and vector search latency through
HeroDB, each against a named baseline measured in the same run.

    .venv/bin/python bench/store.py [--objects 50000] [--dim 512] [--queries 200]

- write: `db.write_scene` of a scene with N objects and N object vectors (validation, DuckDB
  transaction, LanceDB rows, compaction) vs the baseline "raw": the same Arrow tables inserted
  into a bare DuckDB file in one transaction plus the same vectors added to a bare LanceDB table.
- search: `Scene.search(vector=..., layer='object', room_id=...)` (scene/version resolution,
  space check, filters, result shaping) vs the baseline "raw LanceDB": the same query with the
  same filter on the very table HeroDB wrote, interleaved so noise hits both alike.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import duckdb
import lancedb
import numpy as np
import pyarrow as pa

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]              # the package itself, ahead of tests/herodb
sys.path.append(str(ROOT / "tests"))    # factories

import herodb  # noqa: E402
from factories import small_house  # noqa: E402
from herodb.model import EmbeddingSet, Object  # noqa: E402
from herodb.validate import validate  # noqa: E402

SPACE = "precomputed:bench:{dim}"


def big_scene(n_objects: int, dim: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    g = small_house()
    c = rng.uniform([0.2, 0.2, 0.0], [7.8, 2.8, 1.5], size=(n_objects, 3))
    g.objects = [Object(1000 + i, 10 if c[i, 0] < 4 else 11, 2, c[i].tolist(),
                        (c[i] - 0.1).tolist(), (c[i] + 0.1).tolist(), f"thing{i % 50}",
                        caption=f"a thing of kind {i % 50}", n_points=100,
                        movable=bool(i % 7 == 0)) for i in range(n_objects)]
    g.navnodes = [n for n in g.navnodes if n.kind == "free"]
    g.edges = [e for e in g.edges if e.kind in ("nav", "adjacent")]
    vec = rng.normal(size=(n_objects, dim)).astype(np.float32)
    vec /= np.linalg.norm(vec, axis=1, keepdims=True)
    g.embeddings = [EmbeddingSet(SPACE.format(dim=dim), np.arange(1000, 1000 + n_objects), vec)]
    return g


def bench_write(n_objects: int, dim: int, tmp: Path) -> dict:
    g = big_scene(n_objects, dim)
    t0 = time.perf_counter()
    with herodb.open(tmp / "db") as db:
        db.write_scene("big", g)
    herodb_s = time.perf_counter() - t0

    tables = validate(g)
    vec = g.embeddings[0].vectors
    t0 = time.perf_counter()
    con = duckdb.connect(str(tmp / "raw.duckdb"))
    con.execute("BEGIN TRANSACTION")
    for name, t in tables.items():
        if t.num_rows:
            con.register("_t", t)
            con.execute(f"CREATE TABLE {name} AS SELECT * FROM _t")
            con.unregister("_t")
    con.execute("COMMIT")
    con.close()
    raw = lancedb.connect(tmp / "raw_vectors")
    raw.create_table("v", pa.table({
        "node_id": pa.array(g.embeddings[0].node_ids, pa.int64()),
        "vector": pa.FixedSizeListArray.from_arrays(pa.array(vec.reshape(-1)), dim)}))
    raw_s = time.perf_counter() - t0
    return {"objects": n_objects, "herodb_s": herodb_s, "raw_s": raw_s,
            "objects_per_s": n_objects / herodb_s, "vectors_per_s": n_objects / herodb_s,
            "raw_objects_per_s": n_objects / raw_s, "ratio": herodb_s / raw_s}


def bench_search(dim: int, queries: int, tmp: Path) -> dict:
    rng = np.random.default_rng(1)
    with herodb.open(tmp / "db") as db:
        scene = db.scene("big")
        space = db.vectors.spaces()[0]
        table = lancedb.connect(tmp / "db" / "vectors").open_table(space["table"])
        where = (f"scene_id = {scene.scene_id} AND version = {scene.version} AND "
                 "layer = 'object' AND room_id = 10")
        hero, raw = [], []
        for _ in range(queries):
            q = rng.normal(size=dim).astype(np.float32)
            q /= np.linalg.norm(q)
            t0 = time.perf_counter()
            scene.search(vector=q, layer="object", room_id=10, k=10)
            hero.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            (table.search(q).distance_type("cosine").where(where, prefilter=True).limit(10)
             .select(["node_id", "layer", "floor_id", "room_id", "label", "_distance"])
             .to_arrow())
            raw.append(time.perf_counter() - t0)
    p = lambda xs, q: float(np.percentile(np.asarray(xs) * 1e3, q))  # noqa: E731
    return {"herodb_p50_ms": p(hero, 50), "herodb_p99_ms": p(hero, 99),
            "raw_p50_ms": p(raw, 50), "raw_p99_ms": p(raw, 99),
            "ratio_p50": p(hero, 50) / p(raw, 50), "ratio_p99": p(hero, 99) / p(raw, 99)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", type=int, default=50_000)
    ap.add_argument("--dim", type=int, default=512)
    ap.add_argument("--queries", type=int, default=200)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        w = bench_write(args.objects, args.dim, Path(tmp))
        print(f"write {w['objects']} objects + vectors: herodb {w['herodb_s']:.2f} s "
              f"({w['objects_per_s']:.0f} objects/s, {w['vectors_per_s']:.0f} vectors/s), "
              f"baseline raw DuckDB+LanceDB {w['raw_s']:.2f} s; ratio {w['ratio']:.2f}x")
        s = bench_search(args.dim, args.queries, Path(tmp))
        print(f"search k=10 layer+room filter: herodb p50 {s['herodb_p50_ms']:.2f} ms "
              f"p99 {s['herodb_p99_ms']:.2f} ms; baseline raw LanceDB p50 {s['raw_p50_ms']:.2f} "
              f"ms p99 {s['raw_p99_ms']:.2f} ms; ratio p50 {s['ratio_p50']:.2f}x "
              f"p99 {s['ratio_p99']:.2f}x")


if __name__ == "__main__":
    main()
