"""herodb demo: generate a house, ingest its rendered scan into an embedded database, print what
was built with a few example queries, and draw it top-down."""
from __future__ import annotations

import os
import time
from pathlib import Path

from herodb.commands.ingest import ProgressBars

NAME = "demo"
HELP = "generate a house, ingest it, query it and draw what was built"


def default_db() -> Path:
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "herodb"


def add_arguments(parser) -> None:
    parser.add_argument("--db", default=None, metavar="DIR",
                        help=f"database directory (default: {default_db()})")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--rooms", type=int, default=6)
    parser.add_argument("--mode", default="mixed", choices=("non-blocking", "blocking", "mixed"))
    parser.add_argument("--scene", default=None, help="scene name (default: demo-house-SEED)")
    parser.add_argument("--png", default=None, metavar="PNG",
                        help="top-down figure (default: DB/SCENE.png)")
    parser.add_argument("--quick", action="store_true",
                        help="quarter-resolution frames, every 8th pose (a minute instead of several)")
    parser.add_argument("--no-progress", action="store_true")


def run(args) -> int:
    import herodb
    from ingest.api import build
    from ingest.render import render_result

    db_dir = Path(args.db) if args.db else default_db()
    db_dir.mkdir(parents=True, exist_ok=True)
    scene = args.scene or f"demo-house-{args.seed}"
    spec = f"synthetic:seed={args.seed},rooms={args.rooms},mode={args.mode}"
    spec += ",stride=8,width=320,height=240" if args.quick else ",stride=4"
    print(f"generating and scanning {spec}")
    bars = ProgressBars(not args.no_progress)
    t0 = time.perf_counter()
    try:
        result = build(spec, progress=bars)
    finally:
        bars.close()
    with herodb.open(db_dir) as db:
        version = db.write_scene(scene, result.graph)
        print(f"\ningested scene {scene!r} version {version} into {db_dir} "
              f"in {time.perf_counter() - t0:.0f} s")
        _summary(result.graph)
        _queries(db.scene(scene, version), result.graph)
    png = Path(args.png) if args.png else db_dir / f"{scene}.png"
    render_result(result, png, title=f"{scene} v{version}: {spec}")
    print(f"\ntop-down view: {png}")
    return 0


def _summary(g) -> None:
    c = g.stats["counts"]
    print(f"  {c['floors']} floor(s), {c['rooms']} rooms, {c['objects']} objects, "
          f"{c['navnodes']} nav nodes ({c['interactive_nodes']} interactive), {c['edges']} edges, "
          f"{c['frames']} frames kept; embedder {g.stats['embedder']}, masks "
          f"{g.stats['mask_provider']}, verifier {g.stats['verifier']} "
          f"({g.stats['verifier_calls']} calls), oracle labels: {g.stats['oracle_labels']}")
    for r in g.rooms:
        print(f"  room {r.id}: {r.label or '?'} ({r.area:.1f} m2) - {r.caption or ''}")
    movable = [o for o in g.objects if o.movable]
    if movable:
        print("  movable obstacles: " + ", ".join(f"{o.label} #{o.id}" for o in movable))


def _queries(scene, g) -> None:
    if scene.stats.get("embedder"):
        for text in ("bedroom", "a room with a sofa and a tv"):
            hits = scene.search(text, layer="room", k=2).to_pylist()
            print(f"\nsearch {text!r} (rooms): " + "; ".join(
                f"#{h['node_id']} {h['label']} ({h['score']:.2f})" for h in hits))
        hits = scene.search("refrigerator", layer="object", k=3).to_pylist()
        print("search 'refrigerator' (objects): " + "; ".join(
            f"#{h['node_id']} {h['label']} ({h['score']:.2f})" for h in hits))
    import networkx as nx

    nav = nx.Graph()
    nav.add_edges_from((e.src, e.dst) for e in g.edges if e.kind in ("nav", "interacts", "stairs"))
    if not nav:
        return
    part = max(nx.connected_components(nav), key=len)
    free = [n for n in g.navnodes if n.kind == "free" and n.id in part]
    if len(free) < 2:
        return
    # between the two free nodes farthest apart in the largest connected part
    a = max(free, key=lambda n: (n.x - free[0].x) ** 2 + (n.y - free[0].y) ** 2)
    b = max(free, key=lambda n: (n.x - a.x) ** 2 + (n.y - a.y) ** 2)
    for interactive in (False, True):
        p = scene.plan_path(a.id, b.id, interactive=interactive)
        moved = ", ".join(f"{i.label} #{i.object_id}" for i in p.interactions) or "nothing"
        print(f"plan {a.id} -> {b.id} ({'interactive' if interactive else 'static'}): "
              + (f"{p.length:.1f} m, cost {p.cost:.1f}, moves {moved}" if p.reachable else "unreachable"))
