"""Fleet benchmark: many buildings.

1. Ingest-many: N small generated houses built one after another in this process (the
   baseline) and on a local Ray instance with 2 workers, same manifest, same run; the wall-time
   ratio (goal <= 0.65 on this 2-core machine) and the per-scene commit time on the driver;
   also the CPU seconds of every process each mode ran (driver, Ray's daemons and workers):
   the fixed cost Ray adds, which stays readable when the machine is too loaded for wall times;
   and a timeline per worker process (first build's start, imports, waits for the text model,
   last build's end).
2. A database of many scenes (default 1,000: the Matterport3D navigation graphs in
   ../shared/data replicated, and every 10th scene a copy of a generated house with text
   embeddings) against a database of one house: p50 of listing (`db.scenes()` and the one-query
   `catalog`), a metadata filter, cross-scene search, one-scene HQL, `plan_path`, SQL over all
   scenes; and the time of deleting one scene at that size. Goal: <= 1.5x the 1-scene database.
   `db.scenes()` is also timed against the query it replaced (row counts from the validity
   ranges per call, `scenes() counted per call`) in the same run.
3. Compaction at that size: every house copy gets `--versions` more versions (one relabelled
   object each), then each is compacted to its newest version (`db.compact`, and one through
   `herodb compact` in a fresh process); time per scene and the store's size before and after.

    python bench/fleet.py [--houses 8] [--house SPEC] [--scenes 1000] [--skip-ray]
                          [--skip-scenes] [--db DIR] [--json OUT]

`--db DIR` keeps the many-scene database in DIR (filled on first use, reused after: compaction
leaves it with the same scenes and one version of each house copy).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

import herodb  # noqa: E402
from herodb.catalog import catalog, find_scenes, search_scenes  # noqa: E402
from herodb.schema import TABLES  # noqa: E402
from ingest.fleet import Capture, build_payload, commit_payload, fingerprint, run_manifest  # noqa: E402

MP3D = ROOT / ".." / "shared" / "data" / "mp3d-connectivity" / "connectivity"
HOUSE = "synthetic:seed={seed},rooms=3,width=128,height=96,stride=20"


def ingest_many(n: int, skip_ray: bool, house: str = HOUSE) -> dict:
    captures = [Capture(house.format(seed=s), f"house-{s}", overrides=["embed.embedder=none"])
                for s in range(1, n + 1)]
    out = {"houses": n, "spec": house.format(seed="N")}
    modes = [("sequential", None)] + ([] if skip_ray else [("ray_local_2_workers", "local")])
    for mode, address in modes:
        with tempfile.TemporaryDirectory(prefix="fleet") as tmp, herodb.open(tmp) as db:
            with TreeCpu() as before:        # this process so far
                pass
            t0, epoch, load = time.perf_counter(), time.time(), round(os.getloadavg()[0], 1)
            with TreeCpu() as tree:
                outcomes = run_manifest(db, captures, ray_address=address,
                                        workers=2 if address else None)
            wall, cpu = time.perf_counter() - t0, tree.seconds() - before.seconds()
        ok = [o for o in outcomes if o.status == "committed"]
        out[f"{mode}_timeline"] = timeline(ok, epoch)
        out[mode] = {"wall_s": round(wall, 1), "committed": len(ok), "load_average_1m": load,
                     "build_s_mean": round(statistics.mean(o.build_s for o in ok), 2),
                     "build_cpu_s_total": round(sum(o.build_cpu_s for o in ok), 1),
                     "stage_cpu_s_total": {k: round(sum(o.stage_cpu_s.get(k, 0.0) for o in ok), 2)
                                           for k in ok[0].stage_cpu_s} if ok else {},
                     "cpu_s_all_processes": round(cpu, 1),
                     # cores the mode kept busy on average: the wall ratio is the CPU ratio
                     # times the sequential run's over Ray's, so it moves with the free cores
                     "cores_busy": round(cpu / wall, 2),
                     "cpu_s_by_process": tree.by_kind(before),
                     "commit_s_p50": round(statistics.median(o.commit_s for o in ok), 3),
                     "commit_s_max": round(max(o.commit_s for o in ok), 3)}
    if "ray_local_2_workers" in out:
        out["wall_ratio_ray_vs_sequential"] = round(
            out["ray_local_2_workers"]["wall_s"] / out["sequential"]["wall_s"], 2)
        out["cpu_ratio_ray_vs_sequential"] = round(
            out["ray_local_2_workers"]["cpu_s_all_processes"]
            / out["sequential"]["cpu_s_all_processes"], 2)
    return out


def timeline(outcomes: list, epoch: float) -> dict:
    """Where a mode's wall time went, in seconds from its start: per worker process, when its
    first build started (Ray's start-up and the worker's boot before it), its imports of the
    ingest stack, its waits for the run's text model, and when its last build ended."""
    workers: dict[str, list] = {}
    for o in outcomes:
        workers.setdefault(o.worker, []).append(o)
    return {w: {"first_build_start_s": round(min(o.started_at for o in os_) - epoch, 2),
                "import_s": round(sum(o.import_s for o in os_), 2),
                "text_wait_s": round(sum(o.text_wait_s for o in os_), 2),
                "builds": len(os_),
                "last_build_end_s": round(max(o.finished_at for o in os_) - epoch, 2)}
            for w, os_ in workers.items()}


class TreeCpu:
    """CPU seconds (user + system) of this process and all its descendants (Ray's daemons and
    workers), polled on a thread: a process that ends counts up to its last poll. `by_kind`
    splits them by what each process is (the driver, a build worker, the text relay, each of
    Ray's daemons), named from its command line."""

    def __init__(self, every: float = 0.25) -> None:
        import psutil

        self._psutil, self.every, self._seen = psutil, every, {}
        self._kinds: dict[tuple[int, float], str] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, daemon=True)

    def _poll(self) -> None:
        me = self._psutil.Process()
        while True:
            for proc in [me, *me.children(recursive=True)]:
                try:
                    t = proc.cpu_times()
                    key = (proc.pid, proc.create_time())
                    self._seen[key] = t.user + t.system
                    # the latest name: a fork shows its parent's command line until it
                    # execs, a worker takes its title once it runs a task or an actor
                    kind = "driver" if proc == me else _kind(proc.cmdline())
                    if kind != "?":
                        self._kinds[key] = kind
                except self._psutil.Error:
                    pass
            if self._stop.wait(self.every):
                return

    def __enter__(self) -> TreeCpu:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()

    def seconds(self) -> float:
        return sum(self._seen.values())

    def by_kind(self, before: TreeCpu) -> dict[str, float]:
        out: dict[str, float] = {}
        for key, cpu in self._seen.items():
            kind = self._kinds.get(key, "?")
            out[kind] = out.get(kind, 0.0) + cpu - before._seen.get(key, 0.0)
        return {k: round(v, 2) for k, v in sorted(out.items(), key=lambda kv: -kv[1])}


_TITLES = {"DashboardAgent": "dashboard agent", "RuntimeEnvAgent": "runtime env agent",
           "TextRelay": "text relay"}


def _kind(cmdline: list[str]) -> str:
    """A Ray process's role from its command line: a worker's title (`ray::IDLE`,
    `ray::build_or_error`, `ray::TextRelay.asks`), a daemon's binary or Python script."""
    if not cmdline:
        return "?"
    if cmdline[0].startswith("ray::"):
        title = cmdline[0][5:].split(".")[0]
        return _TITLES.get(title, "build worker")
    script = next((Path(a) for a in cmdline[1:] if a.endswith(".py")), None)
    if script is None:
        return Path(cmdline[0]).name             # gcs_server, raylet
    if script.stem == "default_worker":
        return "worker boot"
    if script.stem in ("agent", "main"):         # before the agents set their titles
        return "runtime env agent" if "runtime_env" in script.parts else "dashboard agent"
    return script.stem


def _p50(fn, reps: int) -> float:
    fn()                                   # warm (caches, embedder)
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _far_pair(scene) -> tuple[int, int]:
    """Two nav nodes of the largest connected piece, as far apart as its extent allows."""
    import networkx as nx
    import numpy as np

    e = scene.table("edges").to_pydict()
    g = nx.Graph((a, b) for a, b, k in zip(e["src"], e["dst"], e["kind"])
                 if k in ("nav", "interacts", "stairs"))
    part = sorted(max(nx.connected_components(g), key=len))
    nodes = scene.table("navnodes").to_pydict()
    xyz = {i: (x, y) for i, x, y in zip(nodes["navnode_id"], nodes["x"], nodes["y"])}
    pts = np.array([xyz[i] for i in part])
    a = int(np.argmin(pts.sum(axis=1)))
    b = int(np.argmax(np.linalg.norm(pts - pts[a], axis=1)))
    return part[a], part[b]


def fill(db, n_scenes: int, house_payload: dict) -> float:
    """n_scenes scenes: MP3D graphs round-robin, every 10th a copy of the house; seconds."""
    scans = sorted(MP3D.glob("*_connectivity.json"))
    t0 = time.perf_counter()
    for i in range(n_scenes):
        if i % 10 == 0:
            commit_payload(db, f"house-copy-{i:04d}", house_payload)
        else:
            scan = scans[i % len(scans)]
            db.ingest(scan, f"{scan.name.split('_')[0]}-{i:04d}")
    return time.perf_counter() - t0


def scenes_counted(db) -> list:
    """The listing `db.scenes()` ran before per-version counts were stored (the baseline):
    one correlated count over the validity ranges per table and scene."""
    counts = ", ".join(
        f"(SELECT count(*) FROM store.{t}_rows x WHERE x.scene_id = s.scene_id AND "
        f"x.from_version <= s.current_version AND x.to_version > s.current_version) AS {t}"
        for t in TABLES)
    return db.cursor().execute(
        f"SELECT s.scene_id, s.name, s.current_version, s.created_at, "
        f"(SELECT list(v.version ORDER BY v.version) FROM store.scene_versions v WHERE "
        f"v.scene_id = s.scene_id AND v.status = 'committed') AS versions, {counts} "
        f"FROM store.scenes s ORDER BY s.name").fetchall()


def calls(db, house: str, reps: int) -> dict[str, float]:
    scene = db.scene(house)
    start, goal = _far_pair(scene)
    scene.nav_graph()
    hql = f"USE SCENE '{house}' MATCH (r:Room)-[:CONTAINS]->(o:Object) RETURN r.label, o.label"
    sql = ("SELECT s.name, count(*) AS n FROM objects o JOIN scenes s USING (scene_id) "
           "GROUP BY s.name ORDER BY n DESC LIMIT 10")
    return {
        "scenes()": _p50(db.scenes, reps),
        "scenes() counted per call": _p50(lambda: scenes_counted(db), max(3, reps // 10)),
        "catalog (one query)": _p50(lambda: catalog(db), reps),
        "find_scenes(min_objects=1)": _p50(lambda: find_scenes(db, min_objects=1), reps),
        "search_scenes k=10": _p50(lambda: search_scenes(db, "a chair", k=10), reps),
        "one-scene search k=10": _p50(lambda: scene.search("a chair", k=10), reps),
        "one-scene HQL": _p50(lambda: db.query(hql), reps),
        "plan_path": _p50(lambda: scene.plan_path(start, goal), reps),
        "SQL over all scenes": _p50(lambda: db.sql(sql), reps),
    }


def _size_mb(path: Path) -> float:
    return round(sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file()) / 2**20, 1)


def compaction(db_dir: Path, versions: int) -> dict:
    """`versions` more versions of every house copy (one relabelled object each), then each
    compacted to its newest: the first through `herodb compact` in a fresh process (opening
    the 1,000-scene store included), the others through `db.compact`; store size around it."""
    with herodb.open(db_dir) as db:
        houses = [n for n in catalog(db)["name"].to_pylist() if n.startswith("house-copy-")]
        obj = db.scene(houses[0]).table("objects")["object_id"][0].as_py()
        t0 = time.perf_counter()
        for j in range(versions):
            for h in houses:
                db.update(h, [{"op": "set_label", "object_id": obj, "label": f"crate {j}"}])
        update_s = time.perf_counter() - t0
    before = _size_mb(db_dir)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "herodb.cli", "compact", houses[0], "--keep", "1",
                    "--db", str(db_dir)], check=True, capture_output=True, env=os.environ)
    cli_s = time.perf_counter() - t0
    times = []
    with herodb.open(db_dir) as db:
        for h in houses[1:]:
            t0 = time.perf_counter()
            db.compact(h, 1)
            times.append(time.perf_counter() - t0)
        left = {s.name: s.versions for s in db.scenes() if s.name in houses}
    assert all(len(v) == 1 for v in left.values()), "compaction left old versions"
    return {"scenes_compacted": len(houses), "versions_dropped_each": versions,
            "updates_s_mean": round(update_s / (versions * len(houses)), 3),
            "herodb_compact_cli_s": round(cli_s, 2),
            "db_compact_s_p50": round(statistics.median(times), 3),
            "db_compact_s_max": round(max(times), 3), "db_compact_s_total": round(sum(times), 1),
            "store_mb_before": before, "store_mb_after": _size_mb(db_dir)}


def many_scenes(n_scenes: int, reps: int, versions: int, keep: str | None) -> dict:
    capture = Capture(HOUSE.format(seed=7), "house", overrides=[])   # text embedder: auto
    payload = build_payload(capture, fingerprint(capture))
    with tempfile.TemporaryDirectory(prefix="fleet1") as one_dir, \
            tempfile.TemporaryDirectory(prefix="fleetN") as tmp_dir:
        many_dir = Path(keep or tmp_dir)
        with herodb.open(one_dir) as one:
            commit_payload(one, "house-copy-0000", payload)
            base = calls(one, "house-copy-0000", reps)
        with herodb.open(many_dir) as many:
            have = len(catalog(many))
            if have not in (0, n_scenes):
                raise SystemExit(f"{many_dir} holds {have} scenes, not {n_scenes}")
            fill_s = fill(many, n_scenes, payload) if have == 0 else None
            big = calls(many, "house-copy-0000", reps)
            t0 = time.perf_counter()
            many.delete_scene("house-copy-0010")
            delete_s = time.perf_counter() - t0
            n = len(catalog(many))
            commit_payload(many, "house-copy-0010", payload)      # back as it was
            hits = search_scenes(many, "a chair", k=10)
        compacted = compaction(many_dir, versions) if versions else None
    rows = {k: {"one_scene_ms": round(base[k] * 1e3, 2), "many_scenes_ms": round(big[k] * 1e3, 2),
                "ratio": round(big[k] / base[k], 2)} for k in base}
    old, new = big["scenes() counted per call"], big["scenes()"]
    return {"scenes": n_scenes, "fill_s": None if fill_s is None else round(fill_s, 1),
            "fill_per_scene_ms": None if fill_s is None else round(fill_s / n_scenes * 1e3, 1),
            "delete_one_scene_s": round(delete_s, 3), "scenes_after_delete": n,
            "scenes_vs_counted_per_call": round(new / old, 3),
            "cross_scene_hit_scenes": sorted(set(hits["scene"].to_pylist()))[:5], "calls": rows,
            "compaction": compacted}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--houses", type=int, default=8)
    p.add_argument("--house", default=HOUSE, help="the houses' spec, {seed} for each one's seed")
    p.add_argument("--scenes", type=int, default=1000)
    p.add_argument("--reps", type=int, default=30)
    p.add_argument("--skip-ray", action="store_true")
    p.add_argument("--skip-ingest", action="store_true")
    p.add_argument("--skip-scenes", action="store_true", help="only the ingest-many part")
    p.add_argument("--versions", type=int, default=2,
                   help="extra versions per house copy before compaction (0: no compaction)")
    p.add_argument("--db", default=None, help="keep the many-scene database here (reused)")
    p.add_argument("--json", default=None)
    args = p.parse_args()
    result = {}
    if not args.skip_ingest:
        result["ingest_many"] = r = ingest_many(args.houses, args.skip_ray, args.house)
        print(json.dumps(r, indent=2), flush=True)
    if args.skip_scenes:
        if args.json:
            Path(args.json).write_text(json.dumps(result, indent=2))
        return 0
    result["many_scenes"] = m = many_scenes(args.scenes, args.reps, args.versions, args.db)
    print(f"\n{m['scenes']} scenes filled in {m['fill_s']} s ({m['fill_per_scene_ms']} ms a "
          f"scene); deleting one took {m['delete_one_scene_s']} s; scenes() / the per-call "
          f"count it replaced: {m['scenes_vs_counted_per_call']}")
    print(f"{'call':>28} {'1 scene ms':>11} {m['scenes']:>6} scenes ms {'ratio':>6}")
    for k, row in m["calls"].items():
        print(f"{k:>28} {row['one_scene_ms']:>11} {row['many_scenes_ms']:>16} {row['ratio']:>6}")
    if m["compaction"]:
        print("compaction:", json.dumps(m["compaction"]))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
