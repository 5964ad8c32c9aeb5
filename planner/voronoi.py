"""Voronoi (medial-axis) navigation graph of a navigable BEV mask.

Raster convention (shared by every HeroDB module): `navigable[r, c]` with `resolution` metres
per cell and `origin = (x0, y0)`; the centre of cell (r, c) lies at world
    x = x0 + (c + 0.5) * resolution,   y = y0 + (r + 0.5) * resolution.
Cells outside the raster count as blocked.

Steps: the distance transform of free space gives each cell its clearance; the
topology-preserving skeleton of free space (skimage `medial_axis`, thinning ordered by distance) is its medial axis, i.e. the
ridges of the Voronoi diagram of the obstacles; ridge cells with less than `min_clearance`
(default 0.2 m, a robot radius: the tips that run into corners, passages no robot fits) are
dropped; the skeleton pixels are traced into branches
between junctions and end points; spurs (a branch from a junction to an end point) shorter than
`min_spur` are pruned repeatedly; fragments whose total ridge length is below `min_fragment`
are dropped; every branch is then sampled at about `spacing` metres (junctions and end points
are always waypoints) and consecutive samples are joined. A loop around an island keeps at least
three waypoints, parallel branches at least one interior waypoint, so cycles survive.
Waypoints sit at height `z`; `clearance` is the distance transform at the waypoint's cell.
"""
from __future__ import annotations

from collections import defaultdict

import networkx as nx
import numpy as np
from scipy import ndimage
from skimage.morphology import medial_axis

from .errors import PlannerInputError
from .navgraph import NavGraph

def _check(navigable: np.ndarray, resolution: float, origin: tuple[float, float]) -> np.ndarray:
    mask = np.asarray(navigable)
    if mask.ndim != 2:
        raise PlannerInputError("navigable", f"expected an H x W mask, got shape {mask.shape}")
    if not (np.isfinite(resolution) and resolution > 0):
        raise PlannerInputError("resolution", f"must be > 0, got {resolution!r}")
    if len(origin) != 2 or not np.isfinite(origin).all():
        raise PlannerInputError("origin", f"expected finite (x0, y0), got {origin!r}")
    return mask.astype(bool)


def clearance_map(navigable: np.ndarray, resolution: float) -> np.ndarray:
    """Metres from each free cell centre to the nearest blocked cell centre (0 on blocked)."""
    padded = np.pad(np.asarray(navigable, bool), 1)
    return ndimage.distance_transform_edt(padded)[1:-1, 1:-1] * resolution


def skeleton(navigable: np.ndarray) -> np.ndarray:
    """Topology-preserving medial-axis skeleton of free space (bool, same shape)."""
    return medial_axis(np.pad(np.asarray(navigable, bool), 1), rng=0)[1:-1, 1:-1]   # seeded tie-breaks


def _pixel_graph(skel: np.ndarray) -> nx.Graph:
    """8-connected skeleton pixels (r, c), without the diagonal shortcuts that make 3-cycles
    (a diagonal step is dropped where a 4-connected route around it exists)."""
    h, w = skel.shape
    p = np.pad(skel, 1)

    def shifted(dr: int, dc: int) -> np.ndarray:
        return p[1 + dr:1 + dr + h, 1 + dc:1 + dc + w]
    g = nx.Graph()
    rr, cc = np.nonzero(skel)
    g.add_nodes_from(zip(rr.tolist(), cc.tolist()))
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        pair = skel & shifted(dr, dc)
        if dr and dc:
            pair &= ~(shifted(dr, 0) | shifted(0, dc))
        r, c = np.nonzero(pair)
        g.add_edges_from(zip(zip(r.tolist(), c.tolist()), zip((r + dr).tolist(), (c + dc).tolist())))
    return g


def _branches(pg: nx.Graph) -> nx.MultiGraph:
    """Key nodes (junction clusters, end points, one pixel per pure loop) joined by branches;
    each branch edge carries its pixel path from end to end."""
    deg = dict(pg.degree)
    junction = {p for p, d in deg.items() if d >= 3}
    cluster: dict[tuple, int] = {}
    rep: dict[int, tuple] = {}
    for i, comp in enumerate(nx.connected_components(pg.subgraph(junction))):
        for p in comp:
            cluster[p] = i
        rep[i] = min(comp)
    nxt = len(rep)
    for p, d in deg.items():
        if d <= 1:
            cluster[p], rep[nxt] = nxt, p
            nxt += 1
    for comp in nx.connected_components(pg):   # pure loops: no key pixel at all
        if not any(p in cluster for p in comp):
            p = min(comp)
            cluster[p], rep[nxt] = nxt, p
            nxt += 1
    bg = nx.MultiGraph()
    bg.add_nodes_from((k, {"pixel": v}) for k, v in rep.items())
    used: set[tuple] = set()
    for p, k in cluster.items():
        for q in pg.neighbors(p):
            inside_cluster = p in junction and q in junction and cluster[q] == k
            if inside_cluster or (p, q) in used:
                continue
            path, prev, cur = [rep[k], p] if p != rep[k] else [p], p, q
            used.add((p, q))
            while cur not in cluster:
                path.append(cur)
                step = [x for x in pg.neighbors(cur) if x != prev]
                prev, cur = cur, step[0]
            used.add((cur, prev))
            end = cluster[cur]
            path += [cur] if cur == rep[end] else [cur, rep[end]]
            bg.add_edge(k, end, path=path)
    return bg


def _length(path: list, resolution: float) -> float:
    a = np.asarray(path, float)
    return float(np.linalg.norm(np.diff(a, axis=0), axis=1).sum() * resolution) if len(a) > 1 else 0.0


def _prune(bg: nx.MultiGraph, resolution: float, min_spur: float) -> None:
    """Drop short junction-to-end-point branches until none is left; fuse key nodes that end
    up on a single branch (degree 2) so their neighbours' lengths are measured whole."""
    changed = True
    while changed:
        changed = False
        for u, v, key, data in list(bg.edges(keys=True, data=True)):
            if not bg.has_edge(u, v, key):
                continue
            du, dv = bg.degree(u), bg.degree(v)
            if u != v and sorted((du, dv))[0] == 1 and max(du, dv) >= 3 \
                    and _length(data["path"], resolution) < min_spur:
                bg.remove_edge(u, v, key)
                bg.remove_node(u if du == 1 else v)
                changed = True
        for k in [k for k in bg.nodes if bg.degree(k) == 2]:
            edges = list(bg.edges(k, keys=True, data=True))
            if len(edges) != 2 or any(a == b for a, b, _, _ in edges):
                continue
            (_, a, ka, da), (_, b, kb, db) = edges
            pa = da["path"] if da["path"][-1] == bg.nodes[k]["pixel"] else da["path"][::-1]
            pb = db["path"] if db["path"][0] == bg.nodes[k]["pixel"] else db["path"][::-1]
            bg.remove_node(k)
            bg.add_edge(a, b, path=pa + pb[1:])
            changed = True


def voronoi_graph(navigable: np.ndarray, resolution: float, origin: tuple[float, float], *,
                  z: float = 0.0, floor: int = 0, spacing: float = 0.5, min_spur: float = 0.6,
                  min_fragment: float | None = None, min_clearance: float = 0.2,
                  id_start: int = 0) -> NavGraph:
    """Waypoint graph on the medial axis of `navigable` (module doc: steps and raster convention)."""
    mask = _check(navigable, resolution, origin)
    if not spacing > 0:
        raise PlannerInputError("spacing", f"must be > 0, got {spacing!r}")
    min_fragment = min_spur if min_fragment is None else min_fragment
    clear = clearance_map(mask, resolution)
    bg = _branches(_pixel_graph(skeleton(mask) & (clear >= min_clearance)))
    _prune(bg, resolution, min_spur)
    for comp in list(nx.connected_components(bg)):
        sub = bg.subgraph(comp)
        if sum(_length(d["path"], resolution) for _, _, d in sub.edges(data=True)) < min_fragment:
            bg.remove_nodes_from(comp)
    index: dict[tuple, int] = {}
    pixels: list[tuple] = []
    edges: list[tuple[int, int]] = []

    def waypoint(p: tuple, fresh: bool = False) -> int:
        if fresh or p not in index:
            index.setdefault(p, len(pixels))
            pixels.append(p)
            return len(pixels) - 1
        return index[p]

    for k in bg.nodes:
        waypoint(bg.nodes[k]["pixel"])
    pair_count = defaultdict(int)
    for u, v in bg.edges():
        pair_count[frozenset((u, v))] += 1
    for u, v, data in bg.edges(data=True):
        path = data["path"]
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(np.asarray(path, float), axis=0), axis=1))])
        total = arc[-1] * resolution
        least = 3 if u == v else 2 if pair_count[frozenset((u, v))] > 1 else 1
        m = max(least, int(round(total / spacing)))
        picks = [int(np.searchsorted(arc, arc[-1] * i / m)) for i in range(1, m)]
        chain = [index[path[0]]] + [waypoint(path[i], fresh=True) for i in picks] + [index[path[-1]]]
        edges += [(a, b) for a, b in zip(chain[:-1], chain[1:]) if a != b]
    rc = np.asarray(pixels, float).reshape(-1, 2)
    xyz = np.column_stack([origin[0] + (rc[:, 1] + 0.5) * resolution,
                           origin[1] + (rc[:, 0] + 0.5) * resolution, np.full(len(rc), float(z))])
    rows = rc.astype(int)
    n = len(rc)
    return NavGraph.from_arrays(np.arange(id_start, id_start + n), xyz, np.full(n, floor),
                                np.asarray(edges, np.int64).reshape(-1, 2) + id_start,
                                clearance=clear[rows[:, 0], rows[:, 1]] if n else np.zeros(0))
