"""Service overhead: concurrent clients on loopback against `herodb serve` for a bounded
time, against the same calls made embedded (threads on the same database) in the same run.

    python bench/service.py [--clients 1,4] [--seconds 5] [--house SPEC] [--mp3d-scan SCAN]
                            [--db DIR] [--calls PlanPath,Health] [--baseline-tree DIR --rounds N]
    python bench/service.py --soak 60 [--clients 16] [--db DIR]

Scenes: a procedural house ingested from the synthetic source with the shipped text embedder
(so Search and Ground embed their text), and one Matterport3D building from
`../shared/data/mp3d-connectivity` (a navigation graph only: PlanPath and Query). Calls:
Search (text embedded in the scene's space), Ground ("find the X in the Y"), PlanPath
(interaction-aware, 64 random node pairs, replayed: after the first round the server answers
them from the responses it keeps per version), PlanPoints (the same between 2,048 random
points near nodes, each asked once per cycle: never answered from a kept response), Query
(HQL, 64 parameter values, replayed: after the first round the server answers them from the
responses it keeps per version, as PlanPath). Each call runs at each client count
(`--clients`, default 1 and 4). Prints QPS and p50/p99 latency per call, embedded (the
baseline) and served, the served/embedded ratios, the latency overhead (served p50 minus
embedded p50: at 1 client what one robot feels per call), the server's and the clients' CPU
time per call, with the cheapest served call (a health check) as the floor; with
--baseline-tree also served by other code (an earlier commit: its server, and its Python
client in the client processes) in the same run, rounds alternating. Any error fails the run.

Method: each served client is its own process with its own channel (robots are separate
processes); embedded clients are threads on one `herodb.Database` (embedded means in the
caller's process). Until 2026-12-16 the served clients were threads of the bench process too:
their gRPC and conversion work then shared one GIL, and each one waited for the others'
Python work, which counted as server overhead.

--soak: clients of mixed calls (all of the above and ListScenes; threads) and one streamed
ingest on one server for the given seconds; fails on any error or if the server's RSS at the
end is more than 10% above its RSS after a warm-up that made each kind of call once.
"""
from __future__ import annotations

import argparse
import functools
import multiprocessing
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
    server_cpu: float = float("nan")      # server CPU seconds per call (served only)
    client_cpu: float = float("nan")      # client CPU seconds per call (served only)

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
    piece = _largest_component(s, nav)
    out["PlanPath"] = [tuple(rng.sample(piece, 2)) for _ in range(64)]
    out["PlanPoints"] = _point_pairs(s, piece, rng)
    if rooms:
        out["Query"] = [(f"USE SCENE {scene} MATCH (r:Room)-[:CONTAINS]->(o:Object) WHERE "
                         "r.id = $room RETURN o.id, o.label, o.movable ORDER BY o.id",
                         {"room": rng.choice(rooms)["room_id"]}) for _ in range(64)]
    else:
        out["Query"] = [(f"USE SCENE {scene} MATCH (a:NavNode)-[r:NAV*1..2]-(b:NavNode) WHERE "
                         "a.id = $node RETURN b.id, r.hops ORDER BY b.id",
                         {"node": rng.choice(nav)}) for _ in range(64)]
    return out


def _point_pairs(scene, piece: list[int], rng: random.Random, n: int = 2048) -> list[tuple]:
    """`n` pairs of points within 0.25 m (x, y) of random nodes of `piece`: a robot plans from
    its own pose, never twice the same, so no kept response can answer (more pairs than a
    version keeps, PATH_RESPONSES, cycled in order)."""
    t = scene.table("navnodes").select(["navnode_id", "x", "y", "z"]).to_pydict()
    at = {i: (x, y, z) for i, x, y, z in zip(t["navnode_id"], t["x"], t["y"], t["z"])}

    def near(node: int) -> tuple[float, float, float]:
        x, y, z = at[node]
        return (x + rng.uniform(-0.25, 0.25), y + rng.uniform(-0.25, 0.25), z)

    return [tuple(near(node) for node in rng.sample(piece, 2)) for _ in range(n)]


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
            "PlanPoints": lambda a: scene.plan_path(a[0], a[1]),
            "Query": lambda a: db.query(a[0], a[1])}


def remote_call(client, scene: str):
    return {"Search": lambda a: client.search(scene, a[0], k=10),
            "Ground": lambda a: client.ground(scene, a[0]),
            "PlanPath": lambda a: client.plan_path(scene, a[0], a[1]),
            "PlanPoints": lambda a: client.plan_path(scene, a[0], a[1]),
            "Query": lambda a: client.query(a[0], a[1])}


def call_loop(call, args: list, first: int, step: int, stop_at: float
              ) -> tuple[list[float], list[str]]:
    """Calls `call` back to back on args[first], args[first + step], ... (cycling) until
    perf_counter reaches `stop_at`: the latencies and the errors (counted, they fail the run)."""
    latencies: list[float] = []
    errors: list[str] = []
    i = first
    while (t0 := time.perf_counter()) < stop_at:
        try:
            call(args[i % len(args)])
        except Exception as exc:  # noqa: BLE001 - counted, reported, fails the run
            errors.append(f"{type(exc).__name__}: {exc}")
        latencies.append(time.perf_counter() - t0)
        i += step
    return latencies, errors


def hammer(make_call, args: list, clients: int, seconds: float) -> Stats:
    """`clients` threads calling back to back for `seconds`."""
    stats, lock = Stats(), threading.Lock()
    stop = time.perf_counter() + seconds

    def worker(k: int) -> None:
        mine, errs = call_loop(make_call(), args, k, clients, stop)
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


def serve(db_path: Path, tree: Path = ROOT) -> tuple[subprocess.Popen, int]:
    """`herodb serve` over `db_path`, run from the source tree `tree` (this one, or a checkout
    of the code to compare against)."""
    path = os.pathsep.join([str(tree), str(tree / "clients" / "python"),
                            os.environ.get("PYTHONPATH", "")])
    proc = subprocess.Popen([sys.executable, "-m", "herodb.cli", "serve", "--db", str(db_path),
                             "--port", "0"], stdout=subprocess.PIPE, text=True, cwd=tree,
                            env={**os.environ, "HF_HUB_OFFLINE": "1", "PYTHONPATH": path})
    line = proc.stdout.readline()
    if not line.startswith("herodb serving on"):
        raise SystemExit(f"the server did not start: {line!r}")
    return proc, int(line.rsplit(":", 1)[1])


def stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    proc.wait(30)


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process `pid` so far (Linux /proc; NaN elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def rss_mb(pid: int) -> float:
    """Resident memory of process `pid` in MiB (Linux /proc; NaN elsewhere)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def health_call(client):
    """The cheapest call there is (grpc.health.v1 Check): the floor under every served call."""
    from grpc_health.v1 import health_pb2, health_pb2_grpc
    stub = health_pb2_grpc.HealthStub(client._channel)
    return lambda a: stub.Check(health_pb2.HealthCheckRequest(), timeout=30)


def served_phase(db_path: Path, tree: Path, work: dict, args) -> dict:
    """Every call served by a server from `tree` at each client count:
    {(scene, call, clients): Stats}, with the server's and the clients' CPU seconds per call."""
    from herodb_client import Client
    proc, port = serve(db_path, tree)
    out = {}
    pool = ClientPool(f"127.0.0.1:{port}", max(args.clients), tree)
    try:
        with Client(f"127.0.0.1:{port}", timeout=120) as warm:   # graphs, embeddings: each
            for scene, calls in work.items():                     # argument once (steady
                for call, args_list in calls.items():             # state, as embedded)
                    for a in args_list:
                        remote_call(warm, scene)[call](a)
        plan = [(scene, call, args_list) for scene, calls in work.items()
                for call, args_list in calls.items()] + [("-", "Health", [()])]
        for scene, call, args_list in plan:
            if args.calls and call not in args.calls:
                continue
            for n in args.clients:
                cpu0 = cpu_seconds(proc.pid)
                out[scene, call, n] = st = pool.hammer(scene, call, args_list, n, args.seconds)
                st.server_cpu = (cpu_seconds(proc.pid) - cpu0) / max(len(st.latencies), 1)
    finally:
        pool.close()
        stop(proc)
    return out


class ClientPool:
    """`size` client processes, each with its own channel to `target`, that call on demand,
    with the client package of the source tree `tree` (the code compared is a tree's server
    and its client: a robot runs both)."""

    def __init__(self, target: str, size: int, tree: Path = ROOT) -> None:
        ctx = multiprocessing.get_context("spawn")   # no fork of a process holding gRPC state
        self.pipes, self.procs = [], []
        for _ in range(size):
            mine, theirs = ctx.Pipe()
            p = ctx.Process(target=_client_process, args=(target, theirs, tree), daemon=True)
            p.start()
            self.pipes.append(mine)
            self.procs.append(p)
        for pipe in self.pipes:
            loaded = Path(pipe.recv())                 # connected, with that tree's client
            if not loaded.is_relative_to(tree / "clients" / "python"):
                raise SystemExit(f"a client process loaded {loaded}, not {tree}'s client")

    def hammer(self, scene: str, call: str, args: list, clients: int, seconds: float
               ) -> Stats:
        """`clients` of the processes calling back to back for `seconds`, from the same
        moment (argument k, k + clients, ... for client k)."""
        start = time.time() + 0.3
        for k, pipe in enumerate(self.pipes[:clients]):
            pipe.send((scene, call, args, k, clients, start, seconds))
        stats, cpu = Stats(), 0.0
        for pipe in self.pipes[:clients]:
            latencies, errors, used = pipe.recv()
            stats.latencies += latencies
            stats.errors += errors
            cpu += used
        stats.elapsed = seconds
        stats.client_cpu = cpu / max(len(stats.latencies), 1)
        return stats

    def close(self) -> None:
        for pipe in self.pipes:
            pipe.send(None)
        for p in self.procs:
            p.join(30)


def _client_process(target: str, pipe, tree: Path) -> None:
    """One client: runs the calls the pool sends until it sends None."""
    sys.path.insert(0, str(tree / "clients" / "python"))   # before the first import of it
    import herodb_client
    with herodb_client.Client(target, timeout=30) as client:
        pipe.send(herodb_client.__file__)
        while (job := pipe.recv()) is not None:
            scene, call, args, k, step, start, seconds = job
            fn = health_call(client) if call == "Health" else remote_call(client, scene)[call]
            fn(args[k % len(args)])                     # this channel's first call of it
            while time.time() < start:
                time.sleep(0.001)
            cpu0 = time.process_time()
            latencies, errors = call_loop(fn, args, k, step, time.perf_counter() + seconds)
            pipe.send((latencies, errors, time.process_time() - cpu0))


def merged(rounds: list[dict]) -> dict:
    """Stats of several rounds of the same calls pooled (rounds alternate between trees, so
    each tree sees the same mix of quiet and busy moments on a shared machine)."""
    out = {}
    for key in rounds[0]:
        s = Stats()
        for r in rounds:
            s.latencies += r[key].latencies
            s.errors += r[key].errors
            s.elapsed += r[key].elapsed
        s.server_cpu = float(np.mean([r[key].server_cpu for r in rounds]))
        s.client_cpu = float(np.mean([r[key].client_cpu for r in rounds]))
        out[key] = s
    return out


def report(args, notes: dict, local: dict, served: dict, base: dict | None) -> bool:
    print(f"{', '.join(map(str, args.clients))} concurrent client(s), {args.seconds:g} s per "
          f"call, client count and mode, {args.rounds} round(s); baseline: the same calls "
          "embedded (threads on one herodb.Database)"
          + (f"; and served by the code at {args.baseline_tree}" if base else ""))
    for name, note in notes.items():
        print(f"  {name}: {note}")
    print("  n: concurrent clients (served: one process each); Health: grpc.health.v1 Check, "
          "the cheapest served call (the floor under every served call); srv/cli ms: server / "
          "client CPU per call; +ms: served p50 minus embedded p50")
    head = (f"{'scene':6} {'call':9} {'n':>2} {'embedded QPS':>12} {'p50 ms':>7} {'p99 ms':>7} "
            f"{'served QPS':>10} {'p50 ms':>7} {'p99 ms':>7} {'srv ms':>6} {'cli ms':>6} "
            f"{'+ms':>6} {'QPS x':>6}")
    if base:
        head += (f" {'base QPS':>8} {'p50 ms':>7} {'p99 ms':>7} {'srv ms':>6} {'+ms':>6} "
                 f"{'vs base':>7}")
    print(head + f" {'errors':>6}")
    failed = False
    for key, se in served.items():
        sq, s50, s99 = se.row()
        lo = local.get(key)
        errors = se.errors + (lo.errors if lo else []) + (base[key].errors if base else [])
        line = (f"{key[0]:6} {key[1]:9} {key[2]:2d} ")
        if lo:
            lq, l50, l99 = lo.row()
            line += f"{lq:12.1f} {l50:7.2f} {l99:7.2f} "
        else:
            l50 = float("nan")
            line += f"{'':>12} {'':>7} {'':>7} "
        line += (f"{sq:10.1f} {s50:7.2f} {s99:7.2f} {se.server_cpu * 1e3:6.2f} "
                 f"{se.client_cpu * 1e3:6.2f} " + (f"{s50 - l50:6.2f} {sq / lo.row()[0]:6.2f}"
                                                   if lo else f"{'':>6} {'':>6}"))
        if base:
            bq, b50, b99 = base[key].row()
            plus = f"{b50 - l50:6.2f}" if lo else f"{'':>6}"
            line += (f" {bq:8.1f} {b50:7.2f} {b99:7.2f} {base[key].server_cpu * 1e3:6.2f} "
                     f"{plus} {sq / bq:7.2f}")
        print(line + f" {len(errors):6d}")
        for e in errors[:3]:
            print(f"    error: {e}")
        failed |= bool(errors)
    return failed


# -- soak -----------------------------------------------------------------------------------
SOAK_FRAMES = "synthetic:seed=1,rooms=3,width=96,height=72,stride=30"
SOAK_INGEST = {"embed": {"embedder": "none"}, "navigation": {"efficiency_threshold": 0.5}}


def soak(db_path: Path, work: dict, args) -> bool:
    """`max(args.clients)` clients of mixed calls (every workload call, ListScenes) for
    `args.soak` seconds while one client streams frames for an ingest. Memory is read after
    a warm-up (each kind of call once, the streamed ingest included, then `args.warmup`
    seconds of the mixed calls) and again at the end; the run fails on any error or if the
    end is more than 10% above the warm-up."""
    from herodb_client import Client
    from ingest.sources import open_source
    frames = list(open_source(SOAK_FRAMES).frames())
    mix = [(scene, call, a) for scene, calls in work.items() for call, args_list in calls.items()
           for a in args_list[:16]] + [("-", "ListScenes", ())] * 8
    proc, port = serve(db_path)
    target = f"127.0.0.1:{port}"
    stats: dict[str, Stats] = {}
    lock = threading.Lock()

    def record(kind: str, seconds: float, error: str | None) -> None:
        with lock:
            s = stats.setdefault(kind, Stats())
            s.latencies.append(seconds)
            if error:
                s.errors.append(error)

    def one(client, scene: str, call: str, a) -> None:
        t0 = time.perf_counter()
        try:
            if call == "ListScenes":
                client.list_scenes()
            else:
                remote_call(client, scene)[call](a)
            record(f"{scene} {call}", time.perf_counter() - t0, None)
        except Exception as exc:  # noqa: BLE001 - counted, reported, fails the run
            record(f"{scene} {call}", time.perf_counter() - t0, f"{type(exc).__name__}: {exc}")

    def ingest(client) -> None:
        t0 = time.perf_counter()
        try:
            job = client.ingest_frames("soak", frames, config=SOAK_INGEST, source="soak")
            final = client.wait_job(job.job_id, timeout=max(args.soak, 60) * 4)
            error = None if final.state == "succeeded" else f"ingest {final.state}: {final.error}"
        except Exception as exc:  # noqa: BLE001
            error = f"{type(exc).__name__}: {exc}"
        record("- IngestFrames", time.perf_counter() - t0, error)

    def mixed(seconds: float, streamed: bool) -> list[tuple[float, float]]:
        """All clients calling for `seconds` (and one streamed ingest); RSS samples."""
        stop_at = time.perf_counter() + seconds

        def worker(k: int) -> None:
            rng = random.Random(k)
            with Client(target, timeout=60) as client:
                while time.perf_counter() < stop_at:
                    one(client, *rng.choice(mix))

        threads = [threading.Thread(target=worker, args=(k,))
                   for k in range(max(args.clients))]
        with Client(target, timeout=300) as streamer:
            if streamed:
                threads.append(threading.Thread(target=ingest, args=(streamer,)))
            t0 = time.perf_counter()
            for t in threads:
                t.start()
            samples = [(0.0, rss_mb(proc.pid))]
            while any(t.is_alive() for t in threads):
                time.sleep(min(5.0, max(stop_at - time.perf_counter(), 0.5)))
                samples.append((time.perf_counter() - t0, rss_mb(proc.pid)))
            for t in threads:
                t.join()
        return samples

    try:
        with Client(target, timeout=300) as c:     # warm-up: each kind of call once, then
            for scene, call, a in {(s, k): (s, k, a) for s, k, a in mix}.values():
                one(c, scene, call, a)
            ingest(c)
        mixed(args.warmup, streamed=False)       # all clients at once (threads, buffers)
        warm = rss_mb(proc.pid)
        warm_errors = [e for st in stats.values() for e in st.errors]
        stats.clear()
        samples = mixed(args.soak, streamed=True)
        end = rss_mb(proc.pid)
    finally:
        stop(proc)
    print(f"soak: {max(args.clients)} clients of mixed calls for {args.soak:g} s and one streamed "
          f"ingest ({len(frames)} frames of {SOAK_FRAMES}) on one server, after a warm-up of "
          f"each kind of call once (an ingest too) and {args.warmup:g} s of the mixed calls")
    print(f"{'call':16} {'calls':>7} {'p50 ms':>8} {'p99 ms':>8} {'errors':>6}")
    failed = bool(warm_errors)
    for e in warm_errors[:3]:
        print(f"    error in the warm-up: {e}")
    for kind in sorted(stats):
        s = stats[kind]
        lat = np.asarray(s.latencies) * 1e3
        print(f"{kind:16} {len(lat):7d} {np.percentile(lat, 50):8.1f} "
              f"{np.percentile(lat, 99):8.1f} {len(s.errors):6d}")
        for e in s.errors[:3]:
            print(f"    error: {e}")
        failed |= bool(s.errors)
    growth = end / warm - 1
    print("server RSS MiB over time: " + ", ".join(f"{t:.0f}s {m:.0f}" for t, m in samples))
    print(f"server RSS after warm-up {warm:.0f} MiB, at the end {end:.0f} MiB "
          f"({growth:+.1%}; limit +10%)")
    failed |= not growth <= 0.10
    total = sum(len(s.errors) for s in stats.values()) + len(warm_errors)
    print("zero errors" if not total else f"ERRORS: {total}")
    return failed


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--clients", help="concurrent clients, a comma list (default 1,4; soak 16)")
    p.add_argument("--seconds", type=float, default=5.0, help="per call and mode")
    p.add_argument("--house", default="synthetic:seed=1,rooms=4,width=128,height=96,stride=8")
    p.add_argument("--mp3d-scan", default="8WUmhLawc2A")
    p.add_argument("--db", type=Path, help="reuse (or create) this database directory")
    p.add_argument("--baseline-tree", type=Path, help="also serve from the source tree at "
                   "this path (e.g. `git archive` of an earlier commit), alternating with "
                   "this tree, and report this tree against it")
    p.add_argument("--rounds", type=int, default=1, help="served rounds per tree")
    p.add_argument("--calls", help="only these calls (a comma list of Search, Ground, "
                   "PlanPath, PlanPoints, Query, Health)")
    p.add_argument("--soak", type=float, metavar="SECONDS",
                   help="instead: a soak of mixed calls and one streamed ingest")
    p.add_argument("--warmup", type=float, default=10.0, help="soak: seconds of mixed calls "
                   "before the first memory reading")
    args = p.parse_args(argv)
    args.clients = [int(n) for n in (args.clients or ("16" if args.soak else "1,4")).split(",")]
    args.calls = set(args.calls.split(",")) if args.calls else None
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    import herodb

    db_path = args.db or Path(tempfile.mkdtemp(prefix="herodb-bench-")) / "db"
    notes = {}
    if not (db_path / "herodb.duckdb").exists():
        notes = build(db_path, args.house, args.mp3d_scan)
    # DuckDB lets one process hold the database: embedded first, then the server over it
    db = herodb.open(db_path)
    work = {scene: workloads(db, scene) for scene in ("house", "mp3d")}
    if args.soak:
        db.close()
        return 1 if soak(db_path, work, args) else 0
    for scene in work:
        s, c = db.scene(scene), db.scene(scene).counts()
        notes.setdefault(scene, f"source {s.source}")
        notes[scene] += (f"; {c['rooms']} rooms, {c['objects']} objects, {c['navnodes']} nav "
                         f"nodes, {c['edges']} edges")
    local = {}
    for scene, calls in work.items():
        embedded = embedded_call(db, scene)          # one Scene shared, as in the server
        for call, args_list in calls.items():
            if args.calls and call not in args.calls:
                continue
            for a in args_list:                                  # warm: each argument once
                embedded[call](a)
            for n in args.clients:
                local[scene, call, n] = hammer(functools.partial(operator.getitem, embedded,
                                                                 call), args_list, n,
                                               args.seconds)
    db.close()
    mine, base = [], []
    for _ in range(args.rounds):
        if args.baseline_tree:
            base.append(served_phase(db_path, args.baseline_tree.resolve(), work, args))
        mine.append(served_phase(db_path, ROOT, work, args))
    failed = report(args, notes, local, merged(mine), merged(base) if base else None)
    print("zero errors" if not failed else "ERRORS: see above")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
