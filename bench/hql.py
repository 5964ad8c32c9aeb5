"""HQL against hand-written SQL on a generated building: compile time, and execution time of
typical queries next to the SQL (or SQL + vector search) a person would write by hand, measured
in the same process run. Prints medians and the ratio HQL / hand-written.

Then HQL against an embedded Cypher engine (Kuzu, `pip install herodb[bench]`) on the largest
Matterport3D building of ../shared/data/mp3d-connectivity (most viewpoints): the same graph in
both, the same queries, run interleaved; p50 per engine and the ratio HQL / Kuzu.

    .venv/bin/python bench/hql.py [--objects 5000] [--grid 40x25] [--reps 15]
                                  [--part all|hand|kuzu]
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# run as a script, bench/ would come first on the path and bench/planner.py shadow `planner`
sys.path[:] = [str(ROOT)] + [p for p in sys.path if Path(p or ".").resolve() != ROOT / "bench"]

import herodb  # noqa: E402
from herodb.model import (Building, Edge, EmbeddingSet, Floor, NavNode, Object,  # noqa: E402
                          Room, SceneGraph)
from herodb.query import compile_text  # noqa: E402

SPACE = "precomputed:bench:16"
LABELS = ["chair", "table", "box", "lamp", "bottle", "book", "plant", "screen"]
ROOM_LABELS = ["kitchen", "bedroom", "office", "bathroom", "hall"]


def grid_building(n_objects: int, nx: int, ny: int, seed: int = 0) -> SceneGraph:
    """One floor of (nx/5) x (ny/5) rooms of 5 x 5 m, a 1 m nav grid over it (4-neighbour
    edges), n_objects random objects in the rooms, random 16-D vectors for rooms and objects."""
    rng = np.random.default_rng(seed)
    g = SceneGraph(source="bench:grid_building")
    g.buildings = [Building(1, "bench")]
    g.floors = [Floor(2, 1, 0, 0.0, 3.0, "ground")]
    rooms, rid = {}, 10
    for i in range(nx // 5):
        for j in range(ny // 5):
            x0, y0 = 5.0 * i, 5.0 * j
            g.rooms.append(Room(rid, 2, [[x0, y0], [x0 + 5, y0], [x0 + 5, y0 + 5], [x0, y0 + 5]],
                                label=ROOM_LABELS[(i + j) % len(ROOM_LABELS)]))
            rooms[(i, j)] = rid
            rid += 1
    oid = 100_000
    for k in range(n_objects):
        c = rng.uniform([0.2, 0.2, 0.1], [nx - 0.2, ny - 0.2, 1.5])
        room = rooms[(int(c[0] // 5), int(c[1] // 5))]
        g.objects.append(Object(oid + k, room, 2, c.tolist(), (c - 0.1).tolist(),
                                (c + 0.1).tolist(), LABELS[k % len(LABELS)], n_points=50 + k % 97,
                                movable=bool(k % 3 == 0)))
    nid = 1_000_000
    ids = {}
    for i in range(nx):
        for j in range(ny):
            ids[(i, j)] = nid
            g.navnodes.append(NavNode(nid, 2, i + 0.5, j + 0.5, 0.0,
                                      room_id=rooms[(i // 5, j // 5)], clearance=0.4))
            nid += 1
    for (i, j), a in ids.items():
        for di, dj in ((1, 0), (0, 1)):
            if (i + di, j + dj) in ids:
                g.edges.append(Edge(a, ids[(i + di, j + dj)], "nav", length=1.0))
    for (i, j), r in rooms.items():
        if (i + 1, j) in rooms:
            g.edges.append(Edge(r, rooms[(i + 1, j)], "adjacent"))
    node_ids = [r.id for r in g.rooms] + [o.id for o in g.objects]
    vec = rng.normal(size=(len(node_ids), 16)).astype(np.float32)
    vec /= np.linalg.norm(vec, axis=1, keepdims=True)
    g.embeddings = [EmbeddingSet(SPACE, np.array(node_ids), vec)]
    return g


def median_times(fns: list, reps: int) -> list[float]:
    """Median seconds of each function, run interleaved so that load on a shared machine
    falls on all of them alike."""
    for fn in fns:
        fn()                                        # warm caches (and check it runs)
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(reps):
        for fn, out in zip(fns, times):
            t = time.perf_counter()
            fn()
            out.append(time.perf_counter() - t)
    return [statistics.median(t) for t in times]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", type=int, default=5000)
    ap.add_argument("--grid", default="40x25", help="nav grid size in metres, NXxNY")
    ap.add_argument("--reps", type=int, default=15)
    ap.add_argument("--part", choices=["all", "hand", "kuzu"], default="all")
    args = ap.parse_args()
    if args.part in ("all", "hand"):
        against_hand(args)
    if args.part in ("all", "kuzu"):
        against_kuzu(args.reps)


def against_hand(args) -> None:
    nx, ny = (int(v) for v in args.grid.split("x"))
    db = herodb.open(Path(tempfile.mkdtemp()) / "db")
    t = time.perf_counter()
    db.write_scene("bench", grid_building(args.objects, nx, ny))
    scene = db.scene("bench")
    counts = scene.counts()
    print(f"scene: {counts['rooms']} rooms, {counts['objects']} objects, {counts['navnodes']} "
          f"nav nodes, {counts['edges']} edges (written in {time.perf_counter() - t:.1f} s)")
    key = [scene.scene_id, scene.version]
    start = 1_000_000 + (nx // 2) * ny + ny // 2          # a nav node mid-floor
    vec = np.random.default_rng(1).normal(size=16)
    vec = (vec / np.linalg.norm(vec)).tolist()

    def hand_similarity():
        ids = db.sql("SELECT o.object_id FROM store.rooms r JOIN store.objects o ON "
                     "o.room_id = r.room_id AND o.scene_id = r.scene_id AND o.version = r.version "
                     "WHERE r.scene_id = ? AND r.version = ? AND r.label = 'kitchen'",
                     params=key)["object_id"].to_pylist()
        hits = scene.search(vector=vec, node_ids=ids, k=len(ids))
        return sorted(zip(hits["score"].to_pylist(), hits["node_id"].to_pylist()),
                      reverse=True)[:10]

    cases = [
        ("1-hop CONTAINS",
         "MATCH (r:Room {label: 'kitchen'})-[:CONTAINS]->(o:Object {movable: true}) "
         "RETURN o.id, o.label", {},
         lambda: db.sql("SELECT o.object_id, o.label FROM store.rooms r JOIN store.objects o "
                        "ON o.room_id = r.room_id AND o.scene_id = r.scene_id AND "
                        "o.version = r.version WHERE r.scene_id = ? AND r.version = ? AND "
                        "r.label = 'kitchen' AND o.movable", params=key)),
        ("3-hop hierarchy",
         "MATCH (b:Building)-[:CONTAINS]->(f:Floor)-[:CONTAINS]->(r:Room)-[:CONTAINS]->"
         "(o:Object) RETURN r.label, count(o) AS n, avg(o.n_points) AS pts", {},
         lambda: db.sql("SELECT r.label, count(*), avg(o.n_points) FROM store.buildings b "
                        "JOIN store.floors f USING (scene_id, version, building_id) "
                        "JOIN store.rooms r USING (scene_id, version, floor_id) "
                        "JOIN store.objects o ON o.room_id = r.room_id AND "
                        "o.scene_id = r.scene_id AND o.version = r.version "
                        "WHERE b.scene_id = ? AND b.version = ? GROUP BY r.label", params=key)),
        ("NAV*1..8 from a node",
         "MATCH (a:NavNode {id: $start})-[r:NAV*1..8]-(b:NavNode) RETURN b.id, r.hops",
         {"start": start},
         lambda: db.sql("""WITH RECURSIVE u AS (
             SELECT src a, dst b FROM store.edges WHERE scene_id = $s AND version = $v AND
                 kind IN ('nav', 'stairs', 'interacts')
             UNION ALL SELECT dst, src FROM store.edges WHERE scene_id = $s AND version = $v AND
                 kind IN ('nav', 'stairs', 'interacts')),
           walk(n, d) AS (SELECT $start, 0 UNION SELECT u.b, walk.d + 1 FROM walk JOIN u
                          ON u.a = walk.n WHERE walk.d < 8)
           SELECT n, min(d) FROM walk WHERE n <> $start GROUP BY n""",
                        params={"s": key[0], "v": key[1], "start": start})),
        ("similarity top-10 in kitchens",
         "MATCH (r:Room {label: 'kitchen'})-[:CONTAINS]->(o:Object) "
         "RETURN o.id, similarity(o, $v) AS s ORDER BY s DESC LIMIT 10", {"v": vec},
         hand_similarity),
    ]
    print(f"\n{'query':30} {'compile':>9} {'HQL':>9} {'its SQL':>9} {'hand':>9} "
          f"{'HQL/hand':>9} {'SQL/hand':>9} rows")
    for name, hql, params, hand in cases:
        n_hql, n_hand = db.query(hql, params).num_rows, len(_rows(hand()))
        assert n_hql == n_hand, (name, n_hql, n_hand)
        compiled = compile_text(hql, params)
        sql_params = {k: v for k, v in dict(compiled.params, scene=key[0], version=key[1]
                                             ).items() if f"${k}" in compiled.sql}
        fns = [lambda: compile_text(hql, params), lambda: db.query(hql, params), hand]  # noqa: B023
        if not compiled.sims:
            fns.append(lambda: db.sql(compiled.sql, params=sql_params))  # noqa: B023
        c, h, s, *q = median_times(fns, args.reps)
        q_ms, q_ratio = (f"{q[0] * 1e3:7.2f}ms", f"{q[0] / s:9.2f}") if q else ("      -  ",
                                                                               "        -")
        print(f"{name:30} {c * 1e3:7.2f}ms {h * 1e3:7.2f}ms {q_ms} {s * 1e3:7.2f}ms "
              f"{h / s:9.2f} {q_ratio} {n_hql}")
    print("\ncompile = parse + compile, no database; HQL = db.query end to end (scene look-up, "
          "similarity scoring, read-only run);\nits SQL = the compiled statement alone through "
          "db.sql; hand = hand-written SQL through db.sql (similarity: SQL for the\ncandidates, "
          "Scene.search over them, sort). Medians of interleaved runs.")
    db.close()


# -- against Kuzu --------------------------------------------------------------------------
MP3D = ROOT.parent / "shared" / "data" / "mp3d-connectivity"
# (name, HQL, Cypher for Kuzu); $id is a nav node of middling degree. HQL's NAV*1..8 gives each
# reachable node once with its fewest hops, which is Kuzu's SHORTEST; Kuzu matches fixed-length
# patterns without HQL's "an edge once per match" rule, so the 2-hop count leaves out the start
KUZU_CASES = [
    ("1-hop neighbours",
     "MATCH (a:NavNode {id: $id})-[:NAV]-(b:NavNode) RETURN b.id AS id ORDER BY id",
     "MATCH (a:NavNode {id: $id})-[:NAV]-(b:NavNode) RETURN b.id AS id ORDER BY id"),
    ("2-hop count",
     "MATCH (a:NavNode {id: $id})-[:NAV]-(b:NavNode)-[:NAV]-(c:NavNode) WHERE c.id <> $id "
     "RETURN count(DISTINCT c) AS n",
     "MATCH (a:NavNode {id: $id})-[:NAV]-(b:NavNode)-[:NAV]-(c:NavNode) WHERE c.id <> $id "
     "RETURN count(DISTINCT c) AS n"),
    ("*1..8 reachability",
     "MATCH (a:NavNode {id: $id})-[r:NAV*1..8]-(b:NavNode) RETURN b.id AS id, r.hops AS hops "
     "ORDER BY id",
     "MATCH p = (a:NavNode {id: $id})-[:NAV* SHORTEST 1..8]-(b:NavNode) WHERE b.id <> $id "
     "RETURN b.id AS id, length(p) AS hops ORDER BY id"),
    ("count by kind",
     "MATCH (n) RETURN n.layer AS kind, count(n) AS n ORDER BY kind",
     "MATCH (n) RETURN lower(label(n)) AS kind, count(n) AS n ORDER BY kind"),
]


def largest_building() -> tuple[str, Path]:
    sizes = {p: len(json.loads(p.read_text()))
             for p in sorted((MP3D / "connectivity").glob("*_connectivity.json"))}
    path = max(sizes, key=lambda p: sizes[p])
    return path.name.split("_")[0], path


def against_kuzu(reps: int) -> None:
    import kuzu
    from bench.service import write_nav_graph
    scan, path = largest_building()
    db = herodb.open(Path(tempfile.mkdtemp()) / "db")
    write_nav_graph(db, path, scan)
    scene = db.scene("mp3d")
    nodes = scene.table("navnodes").select(["navnode_id", "kind", "floor_id"]).to_pylist()
    edges = scene.table("edges").select(["src", "dst", "kind"]).to_pylist()
    print(f"\nKuzu {kuzu.__version__} against HQL on {scan}: {len(nodes)} nav nodes, "
          f"{len(edges)} edges, {len(scene.table('floors'))} floors")
    conn = kuzu.Connection(kuzu.Database(str(Path(tempfile.mkdtemp()) / "kuzu")))
    load_kuzu(conn, scene, nodes, edges)
    degree: dict[int, int] = {}
    for e in edges:
        for end in (e["src"], e["dst"]):
            degree[end] = degree.get(end, 0) + 1
    start = sorted(degree, key=lambda n: (degree[n], n))[len(degree) // 2]
    params = {"id": start}
    print(f"start node {start} (degree {degree[start]}); p50 of {reps} interleaved runs; "
          "Kuzu through Connection.execute, HQL through db.query (default engine: matched in "
          "memory; 'HQL sql': engine='sql', the compiled statement in DuckDB)")
    print(f"\n{'query':22} {'HQL p50':>9} {'HQL sql':>9} {'Kuzu p50':>9} {'HQL/Kuzu':>9} "
          f"{'sql/Kuzu':>9} rows")
    for name, hql, cypher in KUZU_CASES:
        used = {k: v for k, v in params.items() if f"${k}" in cypher}
        theirs = [tuple(r) for r in conn.execute(cypher, used).get_all()]
        for engine in ("sql", "memory", "auto"):
            ours = [tuple(r.values()) for r in db.query(hql, used, engine=engine).to_pylist()]
            assert ours == theirs, (name, engine, ours[:5], theirs[:5])
        h, s, k = median_times([lambda: db.query(hql, used),  # noqa: B023
                                lambda: db.query(hql, used, engine="sql"),  # noqa: B023
                                lambda: conn.execute(cypher, used).get_all()], reps)  # noqa: B023
        print(f"{name:22} {h * 1e3:7.2f}ms {s * 1e3:7.2f}ms {k * 1e3:7.2f}ms {h / k:9.2f} "
              f"{s / k:9.2f} {len(ours)}")
    db.close()


def load_kuzu(conn, scene, nodes: list[dict], edges: list[dict]) -> None:
    """The scene's building, floors and nav graph as Kuzu node and relationship tables."""
    conn.execute("CREATE NODE TABLE Building(id INT64, PRIMARY KEY (id))")
    conn.execute("CREATE NODE TABLE Floor(id INT64, PRIMARY KEY (id))")
    conn.execute("CREATE NODE TABLE NavNode(id INT64, kind STRING, floor_id INT64, "
                 "PRIMARY KEY (id))")
    conn.execute("CREATE REL TABLE NAV(FROM NavNode TO NavNode, kind STRING)")
    for label, table, column in (("Building", "buildings", "building_id"),
                                 ("Floor", "floors", "floor_id")):
        ids = scene.table(table).column(column).to_pylist()
        conn.execute(f"UNWIND $ids AS i CREATE (:{label} {{id: i}})", {"ids": ids})
    conn.execute("UNWIND $rows AS r CREATE (:NavNode {id: r.navnode_id, kind: r.kind, "
                 "floor_id: r.floor_id})", {"rows": nodes})
    conn.execute("UNWIND $rows AS r MATCH (a:NavNode {id: r.src}), (b:NavNode {id: r.dst}) "
                 "CREATE (a)-[:NAV {kind: r.kind}]->(b)",
                 {"rows": [e for e in edges if e["kind"] in ("nav", "stairs", "interacts")]})


def _rows(result) -> list:
    return result if isinstance(result, list) else result.to_pylist()


if __name__ == "__main__":
    main()
