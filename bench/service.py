"""Service overhead: N concurrent clients on loopback against `herodb serve` for a bounded
time, against the same calls made embedded (N threads on the same database) in the same run.

    python bench/service.py [--clients 4] [--seconds 5] [--house SPEC] [--mp3d-scan SCAN]

Scenes: a procedural house ingested from the synthetic source with the shipped text embedder
(so Search and Ground embed their text), and one Matterport3D building from
`../shared/data/mp3d-connectivity` (a navigation graph only: PlanPath and Query). Calls:
Search (text embedded in the scene's space), Ground ("find the X in the Y"), PlanPath
(interaction-aware, random node pairs), Query (HQL). Prints QPS and p50/p99 latency per call,
embedded (the baseline) and served, and the served/embedded ratios; any error fails the run.
"""
from __future__ import annotations

import argparse
import functools
import operator
import os
import random
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# run as a script, bench/ would come first on the path and bench/planner.py shadow `planner`
sys.path[:] = [str(ROOT)] + [p for p in sys.path if Path(p or ".").resolve() != ROOT / "bench"]
MP3D = ROOT.parent / "shared" / "data" / "mp3d-connectivity"
INGEST = {"navigation": {"efficiency_threshold": 0.5}}   # the default NaN cannot be recorded


@dataclass
class Stats:
    latencies: list[float] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    elapsed: float = 0.0

    def row(self) -> tuple[float, float, float]:
        lat = np.asarray(self.latencies) * 1e3
        return (len(lat) / self.elapsed, float(np.percentile(lat, 50)),
                float(np.percentile(lat, 99)))


# -- scenes ---------------------------------------------------------------------------------
def build(db_path: Path, house: str, scan: str) -> dict[str, str]:
    import herodb
    notes = {}
    with herodb.open(db_path) as db:
        t0 = time.perf_counter()
        try:
            db.ingest(house, "house", config=INGEST)
            notes["house"] = f"{house}, ingested in {time.perf_counter() - t0:.0f} s"
        except Exception as exc:  # noqa: BLE001 - fall back to a generated graph, say so
            db.write_scene("house", factory_house())
            notes["house"] = (f"tests/factories.small_house(n_extra_objects=300) with MiniLM "
                              f"vectors (ingest of {house} failed: {type(exc).__name__}: "
                              f"{str(exc).splitlines()[0]})")
        path = MP3D / "connectivity" / f"{scan}_connectivity.json"
        try:
            db.ingest(path, "mp3d", format="mp3d-connectivity", config=INGEST)
            notes["mp3d"] = f"{scan} (ingested)"
        except Exception as exc:  # noqa: BLE001 - fall back to the bare nav graph, say so
            write_nav_graph(db, path, scan)
            notes["mp3d"] = (f"{scan} (nav graph written directly: ingest of "
                             f"mp3d-connectivity failed: {type(exc).__name__})")
    return notes


def factory_house():
    """The hand-made two-room house with 300 extra random objects, its vectors embedded by
    the shipped text embedder from labels and captions."""
    sys.path.insert(0, str(ROOT / "tests"))
    from factories import small_house
    from herodb.embed import DEFAULT_TEXT_EMBEDDER, load_embedder
    from herodb.model import EmbeddingSet
    g = small_house(n_extra_objects=300)
    nodes = [(n.id, " ".join(x for x in (n.label, n.caption) if x)) for n in g.rooms + g.objects]
    embedder = load_embedder(DEFAULT_TEXT_EMBEDDER)
    g.embeddings = [EmbeddingSet(embedder.model_id, np.array([i for i, _ in nodes]),
                                 embedder.embed_text([t for _, t in nodes]))]
    return g


def write_nav_graph(db, path: Path, scan: str) -> None:
    """The building's connectivity as a scene of floors and nav nodes (no rooms/objects)."""
    from herodb.model import Building, Edge, Floor, NavNode, SceneGraph
    from ingest.sources import open_source
    nav = open_source(path, format="mp3d-connectivity").nav_graph()
    floors = sorted(set(int(f) for f in nav.floor))
    heights = nav.floor_heights or [float(np.min(nav.xyz[nav.floor == f, 2])) for f in floors]
    g = SceneGraph(source=f"mp3d:{scan}")
    g.buildings = [Building(1, scan)]
    g.floors = [Floor(10 + f, 1, f, float(heights[f]), float(heights[f]) + 3.0, f"level {f}")
                for f in floors]
    g.navnodes = [NavNode(1000 + i, 10 + int(nav.floor[i]), *map(float, nav.xyz[i]))
                  for i in range(len(nav.ids))]
    g.edges = [Edge(1000 + int(a), 1000 + int(b), "nav") for a, b in nav.edges]
    db.write_scene("mp3d", g)


# -- workloads ------------------------------------------------------------------------------
def workloads(db, scene: str) -> dict[str, list]:
    """Per call, a list of argument tuples (drawn once, replayed identically both ways)."""
    s = db.scene(scene)
    rng = random.Random(0)
    nav = s.table("navnodes").column("navnode_id").to_pylist()
    rooms = [r for r in s.table("rooms").select(["room_id", "label"]).to_pylist() if r["label"]]
    objects = [o for o in s.table("objects").select(["label"]).column("label").to_pylist() if o]
    out: dict[str, list] = {}
    if objects and s.embeddings:
        out["Search"] = [(rng.choice(objects),) for _ in range(64)]
        out["Ground"] = [(f"find the {rng.choice(objects)} in the {rng.choice(rooms)['label']}",)
                         for _ in range(64)]
    out["PlanPath"] = [tuple(rng.sample(_largest_component(s, nav), 2)) for _ in range(64)]
    if rooms:
        out["Query"] = [(f"USE SCENE {scene} MATCH (r:Room)-[:CONTAINS]->(o:Object) WHERE "
                         "r.id = $room RETURN o.id, o.label, o.movable ORDER BY o.id",
                         {"room": rng.choice(rooms)["room_id"]}) for _ in range(64)]
    else:
        out["Query"] = [(f"USE SCENE {scene} MATCH (a:NavNode)-[r:NAV*1..2]-(b:NavNode) WHERE "
                         "a.id = $node RETURN b.id, r.hops ORDER BY b.id",
                         {"node": rng.choice(nav)}) for _ in range(64)]
    return out


def _largest_component(scene, nav: list[int]) -> list[int]:
    """Nav nodes of the biggest connected piece of the graph (random pairs across pieces
    would time only the planner's early "unreachable")."""
    import networkx as nx
    e = scene.table("edges").to_pydict()
    g = nx.Graph()
    g.add_nodes_from(nav)
    g.add_edges_from((a, b) for a, b, k in zip(e["src"], e["dst"], e["kind"])
                     if k in ("nav", "interacts", "stairs"))
    return sorted(max(nx.connected_components(g), key=len))


def embedded_call(db, scene_name: str):
    scene = db.scene(scene_name)
    scene.nav_graph()   # load once, as the server's scene cache does
    return {"Search": lambda a: scene.search(a[0], k=10),
            "Ground": lambda a: scene.ground(a[0]),
            "PlanPath": lambda a: scene.plan_path(a[0], a[1]),
            "Query": lambda a: db.query(a[0], a[1])}


def remote_call(client, scene: str):
    return {"Search": lambda a: client.search(scene, a[0], k=10),
            "Ground": lambda a: client.ground(scene, a[0]),
            "PlanPath": lambda a: client.plan_path(scene, a[0], a[1]),
            "Query": lambda a: client.query(a[0], a[1])}


def _dealer(clients: list, scene: str, call: str):
    """A maker of `call` functions, each on the next of `clients` (one per worker)."""
    pool = iter(clients)
    return lambda: remote_call(next(pool), scene)[call]


def hammer(make_call, args: list, clients: int, seconds: float) -> Stats:
    """`clients` threads calling back to back for `seconds`."""
    stats, lock = Stats(), threading.Lock()
    stop = time.perf_counter() + seconds

    def worker(k: int) -> None:
        call, i, mine, errs = make_call(), k, [], []
        while time.perf_counter() < stop:
            t0 = time.perf_counter()
            try:
                call(args[i % len(args)])
            except Exception as exc:  # noqa: BLE001 - counted, reported, fails the run
                errs.append(f"{type(exc).__name__}: {exc}")
            mine.append(time.perf_counter() - t0)
            i += clients
        with lock:
            stats.latencies += mine
            stats.errors += errs

    t0 = time.perf_counter()
    threads = [threading.Thread(target=worker, args=(k,)) for k in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    stats.elapsed = time.perf_counter() - t0
    return stats


def serve(db_path: Path) -> tuple[subprocess.Popen, int]:
    proc = subprocess.Popen([sys.executable, "-m", "herodb.cli", "serve", "--db", str(db_path),
                             "--port", "0"], stdout=subprocess.PIPE, text=True, cwd=ROOT,
                            env={**os.environ, "HF_HUB_OFFLINE": "1"})
    line = proc.stdout.readline()
    if not line.startswith("herodb serving on"):
        raise SystemExit(f"the server did not start: {line!r}")
    return proc, int(line.rsplit(":", 1)[1])


def report(args, notes: dict, local: dict, served: dict) -> bool:
    print(f"{args.clients} concurrent clients, {args.seconds:g} s per call and mode; "
          "baseline: the same calls embedded (threads on one herodb.Database)")
    for name, note in notes.items():
        print(f"  {name}: {note}")
    print(f"{'scene':6} {'call':9} {'embedded QPS':>12} {'p50 ms':>7} {'p99 ms':>7} "
          f"{'served QPS':>10} {'p50 ms':>7} {'p99 ms':>7} {'p50 x':>6} {'+ms':>6} {'QPS x':>6} "
          f"{'errors':>6}")
    failed = False
    for key, lo in local.items():
        se = served[key]
        (lq, l50, l99), (sq, s50, s99) = lo.row(), se.row()
        errors = lo.errors + se.errors
        print(f"{key[0]:6} {key[1]:9} {lq:12.1f} {l50:7.2f} {l99:7.2f} {sq:10.1f} "
              f"{s50:7.2f} {s99:7.2f} {s50 / l50:6.2f} {s50 - l50:6.2f} {sq / lq:6.2f} "
              f"{len(errors):6d}")
        for e in errors[:3]:
            print(f"    error: {e}")
        failed |= bool(errors)
    return failed


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--clients", type=int, default=4)
    p.add_argument("--seconds", type=float, default=5.0, help="per call and mode")
    p.add_argument("--house", default="synthetic:seed=1,rooms=4,width=128,height=96,stride=8")
    p.add_argument("--mp3d-scan", default="8WUmhLawc2A")
    p.add_argument("--db", type=Path, help="reuse (or create) this database directory")
    args = p.parse_args(argv)
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    import herodb
    from herodb_client import Client

    db_path = args.db or Path(tempfile.mkdtemp(prefix="herodb-bench-")) / "db"
    notes = {}
    if not (db_path / "herodb.duckdb").exists():
        notes = build(db_path, args.house, args.mp3d_scan)
    # DuckDB lets one process hold the database: embedded first, then the server over it
    db = herodb.open(db_path)
    work = {scene: workloads(db, scene) for scene in ("house", "mp3d")}
    for scene in work:
        s, c = db.scene(scene), db.scene(scene).counts()
        notes.setdefault(scene, f"source {s.source}")
        notes[scene] += (f"; {c['rooms']} rooms, {c['objects']} objects, {c['navnodes']} nav "
                         f"nodes, {c['edges']} edges")
    local = {}
    for scene, calls in work.items():
        embedded = embedded_call(db, scene)          # one Scene shared, as in the server
        for call, args_list in calls.items():
            embedded[call](args_list[0])                                  # warm
            local[scene, call] = hammer(functools.partial(operator.getitem, embedded, call),
                                        args_list, args.clients, args.seconds)
    db.close()
    proc, port = serve(db_path)
    served = {}
    try:
        with Client(f"127.0.0.1:{port}", timeout=120) as warm:   # load embedders, graphs
            for scene, calls in work.items():
                for call, args_list in calls.items():
                    remote_call(warm, scene)[call](args_list[0])
        for scene, calls in work.items():
            for call, args_list in calls.items():
                clients = [Client(f"127.0.0.1:{port}", timeout=30)
                           for _ in range(args.clients)]
                served[scene, call] = hammer(_dealer(clients, scene, call), args_list,
                                             args.clients, args.seconds)
                for c in clients:
                    c.close()
    finally:
        proc.terminate()
        proc.wait(30)
    failed = report(args, notes, local, served)
    print("zero errors" if not failed else "ERRORS: see above")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
