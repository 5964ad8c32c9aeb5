"""Update benchmark: one-object updates of a large scene, against rewriting the whole graph.

    .venv/bin/python bench/updates.py [--objects 5000] [--dim 512] [--updates 40]

The scene is the test house (rooms, corridor, a door with a movable carton, floor map) with
N extra objects, each with a vector in a precomputed space. Measured in one run:
- `db.update` of one object (set_label / move_object / set_movable in turn): p50/p99 ms, also
  per op (set_label and a move across rooms add the object's new vector row to LanceDB and
  record the old row's close in DuckDB, folded into LanceDB every 16th such update;
  set_movable writes DuckDB rows only);
- bytes the store grows per one-object update (DuckDB checkpointed, LanceDB as left by the
  writes) against the bytes of the whole scene (what each version cost when every version was
  a copy), and table rows + vector rows added per update against the scene's rows;
- `report_interaction` (failed push on the carton) then `plan_path` through the door on the
  new current version, ms;
- baseline: the same one-object change done by rewriting the whole graph (read the graph,
  edit it, `write_scene`), p50 ms.
Each update and rewrite is timed by the wall clock and by the CPU time of the whole process
(every thread: DuckDB's, LanceDB's, the vector worker's), which a shared, loaded machine
inflates far less than the wall clock; updates also by the CPU time of the calling thread
alone (its Python and the DuckDB statements it runs, not the LanceDB add on the worker).
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]
sys.path.append(str(ROOT / "tests"))    # factories

import herodb  # noqa: E402
from factories import small_house  # noqa: E402
from herodb.model import EmbeddingSet, Object  # noqa: E402
from herodb.schema import TABLES  # noqa: E402

SPACE = "precomputed:bench-updates:{dim}"


def big_house(n_objects: int, dim: int, seed: int = 0):
    """The test house plus N small objects off the corridor (y 2.2..2.8), with vectors."""
    rng = np.random.default_rng(seed)
    g = small_house()
    c = rng.uniform([0.3, 2.2, 0.0], [7.7, 2.8, 1.0], size=(n_objects, 3))
    g.objects += [Object(1000 + i, 10 if c[i, 0] < 4 else 11, 2, c[i].tolist(),
                         (c[i] - 0.05).tolist(), (c[i] + 0.05).tolist(), f"thing{i % 50}",
                         caption=f"a thing of kind {i % 50}", n_points=100)
                  for i in range(n_objects)]
    ids = np.array([o.id for o in g.objects if o.id >= 1000] + [10, 11, 20, 21, 22, 23])
    vec = rng.normal(size=(len(ids), dim)).astype(np.float32)
    vec /= np.linalg.norm(vec, axis=1, keepdims=True)
    g.embeddings = [EmbeddingSet(SPACE.format(dim=dim), ids, vec)]
    return g


def disk_bytes(db: herodb.Database) -> int:
    db.cursor().execute("CHECKPOINT")
    return sum(f.stat().st_size for f in db.path.rglob("*") if f.is_file())


def stored_rows(db: herodb.Database) -> int:
    cur = db.cursor()
    return sum(cur.execute(f"SELECT count(*) FROM store.{t}_rows").fetchall()[0][0]
               for t in TABLES)


def vector_rows(db: herodb.Database) -> int:
    return sum(s["rows"] for s in db.vectors.spaces())


def one_object_op(i: int, rng: np.random.Generator, n_objects: int) -> dict:
    oid = 1000 + int(rng.integers(n_objects))
    kind = ("set_label", "move_object", "set_movable")[i % 3]
    if kind == "set_label":
        return {"op": kind, "object_id": oid, "label": f"relabelled {i}"}
    if kind == "move_object":
        return {"op": kind, "object_id": oid,
                "centroid": [float(rng.uniform(0.3, 7.7)), float(rng.uniform(2.3, 2.7)), 0.5]}
    return {"op": kind, "object_id": oid, "movable": False, "source": "user"}


def ms(values: list[float]) -> dict:
    a = np.asarray(values) * 1000
    return {"p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)),
            "n": len(a)}


def run(n_objects: int, dim: int, n_updates: int, tmp: Path) -> dict:
    rng = np.random.default_rng(1)
    with herodb.open(tmp / "db") as db:
        db.write_scene("house", big_house(n_objects, dim))
        scene_bytes = disk_bytes(db)
        rows0, vrows0 = stored_rows(db), vector_rows(db)
        before, rows1, vrows1 = scene_bytes, rows0, vrows0

        update_s, update_cpu, by_op, cpu_by_op, thread_by_op = [], [], {}, {}, {}
        for i in range(n_updates):
            op = one_object_op(i, rng, n_objects)
            t0, c0, th0 = time.perf_counter(), time.process_time(), time.thread_time()
            db.update("house", [op])
            update_s.append(time.perf_counter() - t0)
            update_cpu.append(time.process_time() - c0)
            by_op.setdefault(op["op"], []).append(update_s[-1])
            cpu_by_op.setdefault(op["op"], []).append(update_cpu[-1])
            thread_by_op.setdefault(op["op"], []).append(time.thread_time() - th0)
        grown = disk_bytes(db) - before
        rows_added = (stored_rows(db) - rows1) / n_updates
        vrows_added = (vector_rows(db) - vrows1) / n_updates

        baseline_s, baseline_cpu = [], []
        for i in range(max(3, n_updates // 4)):
            t0, c0 = time.perf_counter(), time.process_time()
            g = db.scene("house").graph()
            next(o for o in g.objects if o.id == 1000 + i).label = f"rewritten {i}"
            db.write_scene("house", g)
            baseline_s.append(time.perf_counter() - t0)
            baseline_cpu.append(time.process_time() - c0)

        t0 = time.perf_counter()
        db.scene("house").report_interaction(23, succeeded=False)
        report_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        blocked = db.scene("house").plan_path(33, 34)
        plan_s = time.perf_counter() - t0
        db.scene("house").report_interaction(23, succeeded=True)
        reopened = db.scene("house").plan_path(33, 34)
    up, base = ms(update_s), ms(baseline_s)
    up_cpu, base_cpu = ms(update_cpu), ms(baseline_cpu)
    return {
        "objects": n_objects + 4, "dim": dim, "scene_rows": rows0, "scene_vector_rows": vrows0,
        "update": up, "update_by_op": {k: ms(v) for k, v in by_op.items()},
        "baseline_rewrite": base,
        "speedup_p50": base["p50_ms"] / up["p50_ms"],
        "update_cpu": up_cpu, "update_cpu_by_op": {k: ms(v) for k, v in cpu_by_op.items()},
        "update_thread_cpu_by_op": {k: ms(v) for k, v in thread_by_op.items()},
        "baseline_rewrite_cpu": base_cpu,
        "speedup_cpu_p50": base_cpu["p50_ms"] / up_cpu["p50_ms"],
        "scene_bytes": scene_bytes,
        "bytes_per_update": grown / n_updates,
        "bytes_per_update_vs_scene": grown / n_updates / scene_bytes,
        "rows_per_update": rows_added, "vector_rows_per_update": vrows_added,
        "report_interaction_ms": report_s * 1000, "plan_path_after_report_ms": plan_s * 1000,
        "blocked_after_failed_push": not blocked.reachable,
        "passable_after_successful_push": bool(reopened.reachable),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--objects", type=int, default=5000)
    p.add_argument("--dim", type=int, default=512)
    p.add_argument("--updates", type=int, default=40)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        print(json.dumps(run(args.objects, args.dim, args.updates, Path(tmp)), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
