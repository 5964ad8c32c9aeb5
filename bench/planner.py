"""Planner benchmark: path queries, K-shell and OMPL refinement, each against a named baseline
measured in the same run.

  .venv/bin/python bench/planner.py [--quick]

- Path queries: `planner.plan` (A*, and scipy Dijkstra with heuristic=False) against networkx
  `dijkstra_path` on the same graph and the same (start, goal) pairs: the R2R_val_seen episodes
  on the real Matterport3D buildings, and random pairs on generated nav graphs of 1k, 10k and
  100k nodes (jittered grids with random walls and diagonals). Per-query p50/p99 and the ratio
  networkx / planner (> 1: planner faster). Search structures are built once per graph (their
  build time is reported apart), as the server keeps them per scene.
- K-shell: `planner.kshell.hero_kshell_factor` (peeling + factor) and `kshell` against networkx
  `core_number` (best of 3 runs below 90k nodes; on an nx.Graph input the time includes the
  conversion to CSR).
- OMPL: `planner.refine_path` time per path on generated rooms with random boxes.
"""
from __future__ import annotations

import argparse
import gc
import json
import sys
import time
from pathlib import Path

import networkx as nx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from planner import NavGraph, plan, refine_path, voronoi_graph  # noqa: E402
from planner.kshell import hero_kshell_factor, kshell  # noqa: E402

DATA = ROOT / ".." / "shared" / "data" / "mp3d-connectivity"


def timed(fn, *args, **kwargs) -> tuple[float, object]:
    t = time.perf_counter()
    out = fn(*args, **kwargs)
    return time.perf_counter() - t, out


def best_of(k: int, fn, *args) -> tuple[float, object]:
    """Fastest of k runs (whole-graph computations; the machine is shared)."""
    runs = [timed(fn, *args) for _ in range(k)]
    return min(r[0] for r in runs), runs[0][1]


def pct(x: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(x) * 1e3, q))


def grid(n_nodes: int, seed: int = 0) -> NavGraph:
    side = int(round(np.sqrt(n_nodes)))
    rng = np.random.default_rng(seed)
    n = side * side
    xy = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2) * 0.5
    xy = xy + rng.uniform(-0.1, 0.1, xy.shape)
    idx = np.arange(n).reshape(side, side)
    e = np.concatenate([np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1),
                        np.stack([idx[:-1, :].ravel(), idx[1:, :].ravel()], 1),
                        np.stack([idx[:-1, :-1].ravel(), idx[1:, 1:].ravel()], 1)[rng.random((side - 1) ** 2) < 0.3]])
    e = e[rng.random(len(e)) < 0.85]
    return NavGraph.from_arrays(np.arange(n), np.column_stack([xy, np.zeros(n)]), np.zeros(n), e)


def compare_queries(name: str, g: NavGraph, pairs: list[tuple[int, int]]) -> dict:
    build_nx, h = timed(g.to_networkx)
    build_pl, _ = timed(plan, g, pairs[0][0], pairs[0][1])          # builds and caches CSR
    t_astar, t_dij, t_nx = [], [], []
    for s, t in pairs:
        dt, a = timed(plan, g, s, t)
        t_astar.append(dt)
        dt, d = timed(plan, g, s, t, heuristic=False)
        t_dij.append(dt)
        try:
            dt, p = timed(nx.dijkstra_path, h, s, t, weight="length")
        except nx.NetworkXNoPath:
            dt, p = dt, None
        t_nx.append(dt)
        if p is not None:
            want = nx.path_weight(h, p, "length")
            assert abs(a.length - want) < 1e-6 and abs(d.length - want) < 1e-6, (name, s, t)
        else:
            assert not a.reachable
    row = {"graph": name, "nodes": len(g), "edges": g.n_edges, "queries": len(pairs),
           "astar_p50_ms": pct(t_astar, 50), "astar_p99_ms": pct(t_astar, 99),
           "dijkstra_p50_ms": pct(t_dij, 50), "dijkstra_p99_ms": pct(t_dij, 99),
           "networkx_p50_ms": pct(t_nx, 50), "networkx_p99_ms": pct(t_nx, 99),
           "ratio_p50_astar": pct(t_nx, 50) / pct(t_astar, 50),
           "ratio_p50_dijkstra": pct(t_nx, 50) / pct(t_dij, 50),
           "first_query_with_build_ms": build_pl * 1e3, "to_networkx_ms": build_nx * 1e3}
    return row


def mp3d_rows() -> list[dict]:
    from ingest.sources.mp3d import read_connectivity
    eps = json.loads((DATA / "R2R_val_seen.json").read_text())
    by_scan: dict[str, list] = {}
    for ep in eps:
        by_scan.setdefault(ep["scan"], []).append(ep)
    t_astar, t_dij, t_nx, nodes = [], [], [], 0
    for scan, group in sorted(by_scan.items()):
        d = read_connectivity(DATA / "connectivity" / f"{scan}_connectivity.json")
        g = NavGraph.from_arrays(np.arange(len(d.ids)), d.xyz, d.floor, d.edges)
        nodes += len(g)
        h = g.to_networkx()
        index = {v: i for i, v in enumerate(d.ids)}
        plan(g, 0, 0)                                                # warm the per-graph cache
        for ep in group:
            s, t = index[ep["path"][0]], index[ep["path"][-1]]
            dt, a = timed(plan, g, s, t)
            t_astar.append(dt)
            dt, _ = timed(plan, g, s, t, heuristic=False)
            t_dij.append(dt)
            dt, p = timed(nx.dijkstra_path, h, s, t, weight="length")
            t_nx.append(dt)
            assert a.node_ids == p == [index[v] for v in ep["path"]]
    return [{"graph": f"MP3D R2R_val_seen ({len(by_scan)} buildings)", "nodes": nodes, "queries": len(t_nx),
             "astar_p50_ms": pct(t_astar, 50), "astar_p99_ms": pct(t_astar, 99),
             "dijkstra_p50_ms": pct(t_dij, 50), "dijkstra_p99_ms": pct(t_dij, 99),
             "networkx_p50_ms": pct(t_nx, 50), "networkx_p99_ms": pct(t_nx, 99),
             "ratio_p50_astar": pct(t_nx, 50) / pct(t_astar, 50),
             "ratio_p50_dijkstra": pct(t_nx, 50) / pct(t_dij, 50)}]


def kshell_rows(graphs: dict[str, NavGraph]) -> list[dict]:
    rows = []
    extra = {"barabasi-albert 100k (m=3)": nx.barabasi_albert_graph(100_000, 3, seed=0)}
    for name, g in list(graphs.items()) + list(extra.items()):
        h = g.to_networkx() if isinstance(g, NavGraph) else g
        reps = 1 if h.number_of_nodes() >= 90_000 else 3
        t_nx, core = best_of(reps, nx.core_number, h)
        t_pl, _ = best_of(reps, hero_kshell_factor, g)
        t_ks, (coreness, _) = best_of(reps, kshell, g)
        nodes = list(h.nodes)
        assert coreness.tolist() == [core[v] for v in nodes]
        rows.append({"graph": name, "nodes": h.number_of_nodes(), "edges": h.number_of_edges(),
                     "networkx_core_number_ms": t_nx * 1e3, "kshell_ms": t_ks * 1e3,
                     "hero_ksif_ms": t_pl * 1e3, "ratio_core_number_over_hero_ksif": t_nx / t_pl})
    return rows


def ompl_rows(n_paths: int) -> list[dict]:
    res, times, refined, saved = 0.05, [], 0, []
    for seed in range(n_paths):
        rng = np.random.default_rng(seed)
        m = np.zeros((160, 160), bool)
        m[2:158, 2:158] = True
        for _ in range(rng.integers(3, 9)):
            r, c = rng.integers(10, 130, 2)
            hh, ww = rng.integers(6, 24, 2)
            m[r:r + hh, c:c + ww] = False
        g = voronoi_graph(m, res, (0.0, 0.0))
        comp = g.components()[0]
        s, t = (int(x) for x in rng.choice(comp, 2, replace=False))
        coarse = plan(g, s, t)
        dt, out = timed(refine_path, coarse, ~m, res, (0.0, 0.0), robot_radius=0.2, time_limit=1.0)
        times.append(dt)
        refined += out.refined
        if out.refined:
            saved.append(1 - out.length / coarse.length)
    return [{"paths": n_paths, "refined": refined, "p50_ms": pct(times, 50), "p99_ms": pct(times, 99),
             "mean_length_saving_pct": 100 * float(np.mean(saved)) if saved else float("nan"),
             "baseline": "coarse Voronoi path (length), same run"}]


def table(rows: list[dict]) -> str:
    keys = list(rows[0])
    fmt = lambda v: f"{v:.3f}" if isinstance(v, float) else str(v)  # noqa: E731
    return "\n".join([" | ".join(keys)] + [" | ".join(fmt(r.get(k, "")) for k in keys) for r in rows])


def main() -> None:
    gc.disable()   # no collector pauses inside the timed calls; memory is small here
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer queries, no 100k graph")
    args = ap.parse_args()
    sizes = [1_000, 10_000] if args.quick else [1_000, 10_000, 100_000]
    graphs = {f"generated {n // 1000}k": grid(n, seed=n) for n in sizes}
    print("== path queries: planner.plan vs networkx.dijkstra_path (ratio = networkx / planner)")
    rows = mp3d_rows() if DATA.is_dir() else []
    for name, g in graphs.items():
        rng = np.random.default_rng(1)
        q = 10 if len(g) >= 90_000 else (20 if args.quick else 50)
        pairs = [tuple(int(x) for x in rng.choice(len(g), 2, replace=False)) for _ in range(q)]
        rows.append(compare_queries(name, g, pairs))
    print(table(rows))
    print("\n== K-shell: planner hero_kshell_factor / kshell vs networkx core_number")
    print(table(kshell_rows(graphs)))
    print("\n== OMPL refinement (RRTConnect on blocked segments + PathSimplifier)")
    print(table(ompl_rows(10 if args.quick else 30)))


if __name__ == "__main__":
    main()
