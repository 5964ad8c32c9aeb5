"""Interaction-aware shortest paths on a NavGraph.

Cost model: a path costs the sum of its edge lengths plus, for every interactive node it passes
(start and goal included), that obstacle's expected interaction cost times `cost_scale`: its
interaction cost, first found: `interaction_costs[object_id]`, the node's own
`interaction_cost`, the category default of `planner.costs`; divided by the node's `movability`
(the verifier's P(movable), NaN = 1; `planner.costs.expected_cost`), so an obstacle the verifier
doubts is tried only when the detour it saves is long. `interactive=False` is the paper's
static baseline: interactive nodes are removed. `max_interactions=K` searches the layered graph
(node, obstacles moved so far <= K), so the answer is the cheapest path moving at most K.

Search: A* over cached CSR arrays with a consistent Euclidean heuristic (`heuristic=True`;
scaled down when some edge is shorter than the straight line between its ends), or scipy's C
Dijkstra (`heuristic=False`; the deadline is then checked before and after the call only).

Snapping: a point (x, y, z) picks the floor whose median node height is nearest its z, then the
nearest (in x, y) free waypoint of that floor; the goal snaps to the nearest such waypoint that
the start can reach (under the same options), so `goal_snap` says how close the agent can get.
With `goal_radius=r` (metres) any reachable waypoint of the goal's floor within r of a point
goal will do, and the one with the cheapest path is taken (the nearest reachable one when none
is that close): a waypoint a little farther from the goal may be much cheaper to reach.
Snap distances are horizontal. An unreachable goal gives PathResult(reachable=False) with empty
waypoints, infinite length and cost, and a message.
"""
from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass, field
from typing import Any, Iterable

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from .costs import category, expected_cost, interaction_cost
from .errors import PlanDeadline, PlannerInputError
from .navgraph import NavGraph

_DEADLINE_EVERY = 64    # A* pops between deadline checks
_CHAINS = 4096           # A* chains kept per search graph (`_chain`)


@dataclass
class Interaction:
    object_id: int
    label: str
    cost: float
    node_id: int
    position: np.ndarray


@dataclass
class PathResult:
    reachable: bool
    length: float
    cost: float
    waypoints: np.ndarray
    node_ids: list[int]
    interactions: list[Interaction]
    start_snap: float
    goal_snap: float
    refined: bool = False
    refine_failed: bool = False
    message: str = ""
    expanded: int = field(default=0, compare=False)   # search states popped (A*) or reached


@dataclass
class _Search:
    """Directed search graph of one option set: weight(u->v) = length + cost(v). `adj[u]` lists
    (v, weight) for A* (pairs: what the search touches, no more), `lengths[u]` the lengths of
    those edges in the same order; `csr` holds the same weights for scipy."""
    adj: list
    lengths: list
    csr: sparse.csr_matrix
    n: int
    layers: int
    node_cost: np.ndarray
    allowed: np.ndarray
    labels: np.ndarray
    h_factor: float
    xyz: list               # [x, y, z] of each search state (node + n * layer)
    interactive: list
    snaps: dict = field(default_factory=dict)   # (floor, among) -> `_candidates`
    chains: dict = field(default_factory=dict)  # (first state, goal row) -> `_chain`


def _node_costs(g: NavGraph, cost_scale: float, overrides: dict[int, float]) -> np.ndarray:
    costs = np.zeros(len(g))
    for i in np.flatnonzero(g.kind == "interactive"):
        oid = int(g.object_id[i])
        own = g.interaction_cost[i]
        c = overrides.get(oid, None if np.isnan(own) else float(own))
        costs[i] = cost_scale * expected_cost(interaction_cost(str(g.object_label[i]), c),
                                              float(g.movability[i]))
    return costs


def _h_factor(g: NavGraph) -> float:
    """Largest f <= 1 with f * |xyz_u - xyz_v| <= length(u, v) on every edge (consistency)."""
    if "h_factor" not in g._cache:
        s, d = g.edge_index()
        straight = np.linalg.norm(g.xyz[s] - g.xyz[d], axis=1)
        pos = straight > 0
        g._cache["h_factor"] = float(min(1.0, (g.edge_length[pos] / straight[pos]).min())) if pos.any() else 1.0
    return g._cache["h_factor"]


def _search_graph(g: NavGraph, interactive: bool, layers: int, forbidden: frozenset[str],
                  cost_scale: float, overrides: dict[int, float]) -> _Search:
    key = ("search", interactive, layers, forbidden, cost_scale, tuple(sorted(overrides.items())))
    cached = g._cache.get(key)
    if cached is not None:
        return cached
    n = len(g)
    inter = g.kind == "interactive"
    allowed = ~inter if not interactive else np.array(
        [not k or category(str(lbl)) not in forbidden for k, lbl in zip(inter, g.object_label)], bool)
    node_cost = _node_costs(g, cost_scale, overrides)
    s, d = g.edge_index()
    ok = allowed[s] & allowed[d]
    src = np.concatenate([s[ok], d[ok]])
    dst = np.concatenate([d[ok], s[ok]])
    length = np.concatenate([g.edge_length[ok]] * 2)
    if layers > 1:   # state = node + n * moved; entering an interactive node moves one layer up
        step = inter[dst].astype(np.int64)
        parts = [(src[f] + n * k, dst[f] + n * (k + step[f]), length[f])
                 for k in range(layers) for f in [k + step < layers]]
        src, dst, length = (np.concatenate(x) for x in zip(*parts))
    w = length + node_cost[dst % n]
    m = n * layers
    order = np.argsort(src, kind="stable")
    src, dst, w, length = src[order], dst[order], w[order], length[order]
    indptr = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=m))])
    # scipy drops explicit zeros from sparse graphs: keep zero-length edges as tiny weights
    csr = sparse.csr_matrix((np.maximum(w, 1e-12), dst, indptr), shape=(m, m))
    pairs = list(zip(dst.tolist(), w.tolist()))
    flat = length.tolist()
    bounds = list(zip(indptr[:-1].tolist(), indptr[1:].tolist()))
    adj = [pairs[a:b] for a, b in bounds]
    lengths = [flat[a:b] for a, b in bounds]
    sub = g.adjacency()[allowed][:, allowed]
    labels = np.full(n, -1, np.int64)
    if allowed.any():
        labels[allowed] = csgraph.connected_components(sub, directed=False)[1]
    out = _Search(adj, lengths, csr, n, layers, node_cost, allowed, labels, _h_factor(g), g.xyz.tolist() * layers,
                  inter.tolist())
    if len([k for k in g._cache if isinstance(k, tuple)]) > 16:   # bound the per-graph cache
        for k in [k for k in g._cache if isinstance(k, tuple)]:
            del g._cache[k]
    g._cache[key] = out
    return out


def _astar(sg: _Search, src: int, goal: int, deadline: float | None) -> tuple[int, dict, int]:
    """(reached goal state or -1, predecessor map, popped count)."""
    adj, n, f, xyz = sg.adj, sg.n, sg.h_factor, sg.xyz
    gx = xyz[goal]
    dist_, push, pop, inf = math.dist, heapq.heappush, heapq.heappop, math.inf
    best = {src: 0.0}
    prev = {src: -1}
    closed = set()
    best_of, close = best.get, closed.add
    heap = [(f * dist_(xyz[src], gx), 0.0, src)]
    popped = 0
    while heap:
        _, gu, u = pop(heap)
        if u in closed:
            continue
        if u % n == goal:
            return u, prev, popped
        close(u)
        popped += 1
        if deadline is not None and popped % _DEADLINE_EVERY == 0 and time.monotonic() > deadline:
            raise PlanDeadline(f"path search passed its deadline after {popped} expansions")
        for v, w in adj[u]:
            nv = gu + w
            if nv < best_of(v, inf):
                best[v] = nv
                prev[v] = u
                push(heap, (nv + f * dist_(xyz[v], gx), nv, v))
    return -1, prev, popped


def _chain(sg: _Search, first: int, goal: int, deadline: float | None
           ) -> tuple[int, tuple[int, ...], int]:
    """`_astar`'s end state, the chain of states to it and the states popped, kept per search
    graph (bounded): a graph never changes, and a robot plans between the same places again
    and again (poses centimetres apart snap to the same nodes)."""
    hit = sg.chains.get((first, goal))
    if hit is None:
        end, prev, expanded = _astar(sg, first, goal, deadline)
        hit = (end, () if end < 0 else _walk(prev.__getitem__, end), expanded)
        if len(sg.chains) >= _CHAINS:
            sg.chains.clear()
        sg.chains[first, goal] = hit
    return hit


def _dijkstra(sg: _Search, src: int, goal: int) -> tuple[int, Any, int]:
    dist, pred = csgraph.dijkstra(sg.csr, directed=True, indices=src, return_predecessors=True)
    states = goal + sg.n * np.arange(sg.layers)
    best = states[int(np.argmin(dist[states]))]
    return (int(best) if np.isfinite(dist[best]) else -1), pred, int(np.isfinite(dist).sum())


def _resolve(g: NavGraph, sg: _Search, value: Any, argument: str,
             among: str | int | None) -> tuple[int, float]:
    """Row index and snap distance of a node id or an (x, y, z) point; a point snaps to the
    nearest free waypoint with edges of its floor, among the search's `allowed` nodes ("allowed")
    or those of one component (its label), any of them when none of those is on that floor."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return g.row(int(value), argument), 0.0
    p = _point(value, argument)
    floor = g.floor_of_point(p)
    for key in (among, None) if among is not None else (None,):
        rows, xs, ys = _candidates(g, sg, floor, key)
        if len(rows):
            d = np.hypot(xs - p[0], ys - p[1])
            i = int(d.argmin())
            return int(rows[i]), float(d[i])
    try:            # nothing to snap to: the graph's own error
        g.nearest_node(p, floor=floor, reachable_only=True)
    except PlannerInputError as exc:
        raise PlannerInputError(argument, str(exc)) from None
    raise AssertionError("a snap candidate was missed")


def _point(value: Any, argument: str) -> np.ndarray:
    try:
        p = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise PlannerInputError(argument, f"expected a node id or an (x, y, z) point, got {value!r}") from None
    if p.shape != (3,) or not all(map(math.isfinite, p.tolist())):
        raise PlannerInputError(argument, f"expected a node id or a finite (x, y, z) point, got {value!r}")
    return p


def _candidates(g: NavGraph, sg: _Search, floor: int, among: str | int | None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows, x and y of the snap candidates of `_resolve` on `floor` (those of
    `NavGraph.nearest_node(reachable_only=True)`, ascending), kept per search graph: every
    point planned on it asks again."""
    key = (floor, among)
    hit = sg.snaps.get(key)
    if hit is None:
        rows, xy = g._snap_candidates(floor, ("free",), True)
        if among is not None:
            keep = sg.allowed[rows] if among == "allowed" else sg.labels[rows] == among
            rows, xy = rows[keep], xy[keep]
        hit = sg.snaps[key] = (rows, xy[:, 0].copy(), xy[:, 1].copy())
    return hit


def _validate(cost_scale: float, max_interactions: int | None, forbidden: Iterable[str],
              overrides: dict[int, float] | None) -> tuple[frozenset[str], dict[int, float]]:
    if not (isinstance(cost_scale, (int, float)) and math.isfinite(cost_scale) and cost_scale >= 0):
        raise PlannerInputError("cost_scale", f"must be a finite number >= 0, got {cost_scale!r}")
    if max_interactions is not None and (not isinstance(max_interactions, (int, np.integer))
                                         or isinstance(max_interactions, bool) or max_interactions < 0):
        raise PlannerInputError("max_interactions", f"must be None or an int >= 0, got {max_interactions!r}")
    if isinstance(forbidden, str):
        raise PlannerInputError("forbidden_categories", "expected a collection of labels, not one string")
    cats = frozenset(category(c) for c in forbidden)
    out: dict[int, float] = {}
    for oid, c in (overrides or {}).items():
        if not isinstance(c, (int, float)) or not math.isfinite(c) or c < 0:
            raise PlannerInputError("interaction_costs", f"object {oid}: cost must be finite and >= 0, got {c!r}")
        out[int(oid)] = float(c)
    return cats, out


def plan(graph: NavGraph, start: Any, goal: Any, *, interactive: bool = True,
         max_interactions: int | None = None, forbidden_categories: Iterable[str] = (),
         cost_scale: float = 1.0, interaction_costs: dict[int, float] | None = None,
         heuristic: bool = True, deadline: float | None = None,
         goal_radius: float | None = None) -> PathResult:
    """Cheapest path from `start` to `goal` (node ids or (x, y, z) points); see the module doc."""
    if not isinstance(graph, NavGraph):
        raise PlannerInputError("graph", f"expected a NavGraph, got {type(graph).__name__}")
    forbidden, overrides = _validate(cost_scale, max_interactions, forbidden_categories, interaction_costs)
    if goal_radius is not None and not (isinstance(goal_radius, (int, float)) and math.isfinite(goal_radius)
                                        and goal_radius >= 0):
        raise PlannerInputError("goal_radius", f"must be None or a finite number >= 0 (metres), got {goal_radius!r}")
    if max_interactions == 0:
        interactive = False
    layers = 1 if max_interactions is None or not interactive else int(max_interactions) + 1
    sg = _search_graph(graph, bool(interactive), layers, forbidden, float(cost_scale), overrides)
    s, start_snap = _resolve(graph, sg, start, "start", "allowed")
    first = s + sg.n if layers > 1 and graph.kind[s] == "interactive" else s
    point_goal = not isinstance(goal, (int, np.integer)) or isinstance(goal, bool)
    # a point goal snaps to the start's component: the nearest waypoint the start can reach
    reach = int(sg.labels[s]) if point_goal and sg.allowed[s] else None
    t, goal_snap = _resolve(graph, sg, goal, "goal", reach)
    if point_goal and goal_radius and goal_snap < goal_radius and reach is not None and sg.allowed[t]:
        t, goal_snap = _cheapest_goal(graph, sg, first, t, np.asarray(goal, float).reshape(-1),
                                      float(goal_radius))
    if deadline is not None and time.monotonic() > deadline:
        raise PlanDeadline("path search passed its deadline before it started")
    if not (sg.allowed[s] and sg.allowed[t]) or sg.labels[s] != sg.labels[t]:
        return _unreachable(start_snap, goal_snap, "the goal is not connected to the start under these options")
    if heuristic:
        end, chain, expanded = _chain(sg, first, t, deadline)
    else:
        end, pred, expanded = _dijkstra(sg, first, t)
        if deadline is not None and time.monotonic() > deadline:
            raise PlanDeadline("path search passed its deadline")
        chain = () if end < 0 else _walk(lambda u: int(pred[u]) if pred[u] >= 0 else -1, end)
    if end < 0:
        return _unreachable(start_snap, goal_snap, f"no path moving at most {max_interactions} obstacles",
                            expanded)
    return _result(graph, sg, chain, start_snap, goal_snap, expanded)


def _unreachable(start_snap: float, goal_snap: float, message: str, expanded: int = 0) -> PathResult:
    return PathResult(False, math.inf, math.inf, np.zeros((0, 3)), [], [], start_snap, goal_snap,
                      message=message, expanded=expanded)


def _cheapest_goal(g: NavGraph, sg: _Search, first: int, nearest: int, goal: np.ndarray,
                   within: float) -> tuple[int, float]:
    """(row, horizontal distance to the goal) of the cheapest-to-reach waypoint of the goal's
    floor within `within` metres of the goal point (the nearest one if none is reachable)."""
    cost = csgraph.dijkstra(sg.csr, directed=True, indices=first)
    cost = cost.reshape(sg.layers, sg.n).min(axis=0)
    d = np.hypot(g.xyz[:, 0] - goal[0], g.xyz[:, 1] - goal[1])
    ok = np.isfinite(cost) & (g.floor == g.floor[nearest]) & (g.kind == "free") & (d <= within + 1e-9)
    if not ok[nearest]:
        return nearest, float(d[nearest])
    rows = np.flatnonzero(ok)
    i = int(rows[np.argmin(cost[rows])])
    return i, float(d[i])


def _walk(prev: Any, end: int) -> tuple[int, ...]:
    chain = [end]
    while (u := prev(chain[-1])) >= 0:
        chain.append(u)
    return tuple(chain[::-1])


def _result(g: NavGraph, sg: _Search, chain: tuple[int, ...], start_snap: float, goal_snap: float,
            expanded: int) -> PathResult:
    """PathResult of a chain of search states."""
    length = 0.0
    adj, lengths = sg.adj, sg.lengths
    for u, v in zip(chain[:-1], chain[1:]):
        for (x, _), ln in zip(adj[u], lengths[u]):
            if x == v:
                length += ln
                break
    n = sg.n
    rows = [u % n for u in chain]
    inter = [Interaction(int(g.object_id[i]), str(g.object_label[i]), float(sg.node_cost[i]),
                         int(g.ids[i]), g.xyz[i].copy())
             for i in rows if sg.interactive[i]]
    return PathResult(True, length, length + sum(x.cost for x in inter), g.xyz[rows],
                      g.ids[rows].tolist(), inter, start_snap, goal_snap, expanded=expanded)
