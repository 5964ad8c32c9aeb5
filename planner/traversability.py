"""Traversability update: candidate obstacles become interactive nodes of the nav graph.

For each candidate (alone, as the paper's "temporarily insert it into G_t"):
1. Insertion: a node at the candidate's position joined to the waypoints of its floor that lie
   within `join_radius` + its largest half extent (distance-adaptive) and that see it: the
   segment to the candidate crosses only navigable cells or the candidate's own footprint
   (the mask marks the obstacle itself blocked). At most one waypoint per 45-degree sector, the
   nearest, so the node joins the sides it blocks rather than a fan of one side.
2. Efficiency filtering, `efficiency=`:
   "kshell": the candidate's HERO KS^IF (planner.kshell) ranked among all nodes of G_t; the
     score is the fraction of the other nodes it beats (0..1). Default threshold 0.75.
   "detour": `detour_saving`, the exact measure: mean drop in shortest-path cost over sampled
     node pairs of its floor when the obstacle becomes passable at its interaction cost
     (metres). Default threshold 0.5 m.
   None: no efficiency filter (every joined candidate goes to the verifier).
   A candidate that joins no waypoint scores 0 and is never kept.
3. Semantic filtering, for the kept ones only (counted): P(movable) is `verifier.score(candidate)`
   where the verifier has one, else 1 or 0 by `verifier.is_movable(candidate)`; confirmed (the
   verdict) = P >= the verifier's `threshold` (0.5 if it has none). Without a verifier every
   kept candidate is confirmed with P = 1.
4. Topological update: the passable candidates join the graph together, as interactive nodes
   with 'interacts' edges and their P(movable) as `movability` (the planner prices a node at
   interaction cost / P). Passable = confirmed, or with `min_probability`, P >= it: the plan
   then weighs the verifier's doubt instead of trusting its verdict, and a candidate judged
   fixed with P = 0.2 is still tried when the detour it saves exceeds five times its cost.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, Sequence, runtime_checkable

import numpy as np
from scipy.sparse import csgraph
from skimage.measure import points_in_poly

from .costs import interaction_cost
from .errors import PlannerInputError
from .kshell import hero_kshell_factor
from .navgraph import NavGraph
from .raster import cells, segment_points

SECTORS = 8
DEFAULT_THRESHOLDS = {"kshell": 0.75, "detour": 0.5}


@dataclass
class Candidate:
    object_id: int
    position: np.ndarray            # (3,) world x, y, z (z: the height its node takes)
    half_extents: np.ndarray        # (2,) axis-aligned half sizes in x, y, or a K x 2 footprint polygon
    label: str
    crop: np.ndarray | None = None  # image crop for the verifier
    floor: int = 0
    interaction_cost: float | None = None

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Which of the points (M x 2) lie in the footprint."""
        fp = np.asarray(self.half_extents, float)
        p = np.asarray(xy, float).reshape(-1, 2)
        if fp.shape == (2,):
            c = np.asarray(self.position, float)[:2]
            return np.all(np.abs(p - c) <= fp + 1e-9, axis=1)
        return points_in_poly(p, fp)

    def radius(self) -> float:
        """Largest distance from the position to the footprint's edge."""
        fp = np.asarray(self.half_extents, float)
        if fp.shape == (2,):
            return float(np.hypot(*fp))
        return float(np.linalg.norm(fp - np.asarray(self.position, float)[:2], axis=1).max())


@runtime_checkable
class MovabilityVerifier(Protocol):
    def is_movable(self, candidate: Candidate) -> bool: ...


@dataclass
class TraversabilityResult:
    graph: NavGraph                 # input graph + confirmed candidates as interactive nodes
    scores: np.ndarray              # efficiency score per candidate (NaN when efficiency=None)
    kept_by_efficiency: np.ndarray  # bool per candidate
    confirmed: np.ndarray           # bool per candidate (kept and verified)
    verifier_calls: int
    node_ids: np.ndarray            # id the candidate's node has / would have
    joins: list[np.ndarray] = field(default_factory=list)  # waypoint ids each candidate joins
    probability: np.ndarray | None = None  # P(movable) per candidate (NaN: not verified)
    passable: np.ndarray | None = None     # bool per candidate: joined the graph


def _validate(c: Candidate, i: int) -> None:
    pos = np.asarray(c.position, float)
    if pos.shape != (3,) or not np.isfinite(pos).all():
        raise PlannerInputError("candidates", f"candidate {i} (object {c.object_id}): position must be a finite (x, y, z)")
    fp = np.asarray(c.half_extents, float)
    if not (fp.shape == (2,) and (fp >= 0).all() or fp.ndim == 2 and fp.shape[1] == 2 and len(fp) >= 3):
        raise PlannerInputError("candidates", f"candidate {i} (object {c.object_id}): half_extents must be (2,) >= 0 or a K x 2 polygon")


def line_of_sight(a: np.ndarray, b: np.ndarray, navigable: np.ndarray, resolution: float,
                  origin: tuple[float, float], candidate: Candidate | None = None) -> bool:
    """Whether the segment a-b (world x, y) crosses only navigable cells, or cells inside
    `candidate`'s footprint (every cell it crosses, exactly). Outside the raster counts as blocked."""
    pts = segment_points(a, b, resolution, origin)
    r, c, inside = cells(pts, resolution, origin, navigable.shape)
    free = np.zeros(len(pts), bool)
    free[inside] = navigable[r[inside], c[inside]]
    if candidate is not None and not free.all():
        free |= candidate.contains(pts)
    return bool(free.all())


def join_candidate(graph: NavGraph, cand: Candidate, navigable: np.ndarray, resolution: float,
                   origin: tuple[float, float], join_radius: float) -> np.ndarray:
    """Ids of the free waypoints the candidate joins (step 1 of the module doc)."""
    pos = np.asarray(cand.position, float)
    on_floor = np.flatnonzero((graph.floor == cand.floor) & (graph.kind == "free"))
    d = np.hypot(*(graph.xyz[on_floor, :2] - pos[:2]).T)
    near = d <= join_radius + cand.radius()
    chosen: dict[int, tuple[float, int]] = {}
    for i, dist in sorted(zip(on_floor[near].tolist(), d[near].tolist()), key=lambda t: t[1]):
        dx, dy = graph.xyz[i, :2] - pos[:2]
        sector = int((np.arctan2(dy, dx) + np.pi) / (2 * np.pi) * SECTORS) % SECTORS
        if sector in chosen:
            continue
        if line_of_sight(graph.xyz[i], pos, navigable, resolution, origin, cand):
            chosen[sector] = (dist, i)
    return graph.ids[sorted(i for _, i in chosen.values())]


def movable_probability(verifier: MovabilityVerifier, cand: Candidate) -> float:
    """The verifier's P(movable): its `score` where it has one, else its verdict as 1 or 0."""
    score = getattr(verifier, "score", None)
    return float(score(cand)) if callable(score) else float(bool(verifier.is_movable(cand)))


def _with_candidates(graph: NavGraph, cands: Sequence[Candidate], ids: Sequence[int],
                     joins: Sequence[np.ndarray], movability: Sequence[float] | None = None
                     ) -> NavGraph:
    if not cands:
        return graph
    extra = NavGraph.from_arrays(
        list(ids), np.array([np.asarray(c.position, float) for c in cands]), [c.floor for c in cands],
        np.zeros((0, 2), np.int64), kind=["interactive"] * len(cands),
        object_id=[c.object_id for c in cands], object_label=[c.label for c in cands],
        interaction_cost=[np.nan if c.interaction_cost is None else c.interaction_cost for c in cands],
        movability=movability)
    merged = graph.merge(extra)
    edges = [(nid, w) for nid, js in zip(ids, joins) for w in js.tolist()]
    return merged.add_edges(np.asarray(edges, np.int64).reshape(-1, 2), kind="interacts") if edges else merged


def kshell_score(graph: NavGraph, node_id: int) -> float:
    """Fraction of the other nodes whose HERO KS^IF is below the node's."""
    f = hero_kshell_factor(graph)
    i = int(graph.index_of(node_id))
    return float((np.delete(f, i) < f[i]).sum() / max(len(f) - 1, 1))


def detour_saving(graph: NavGraph, cand: Candidate, joins: np.ndarray, *, pairs: int = 64,
                  seed: int = 0, unreachable_saving: float | None = None) -> float:
    """Mean drop in shortest-path cost between sampled node pairs of the candidate's floor when
    it becomes passable at its interaction cost (metres; exact for the sampled sources: every
    node of the floor is a target). A pair the obstacle newly connects counts
    `unreachable_saving` (default: the longest finite cost among the sampled pairs, i.e. at
    least as much as the worst real detour)."""
    if len(joins) == 0:
        return 0.0
    floor_rows = np.flatnonzero((graph.floor == cand.floor) & (graph.kind == "free"))
    if len(floor_rows) < 2:
        return 0.0
    rng = np.random.default_rng(seed)
    src = rng.choice(floor_rows, size=min(pairs, len(floor_rows)), replace=False)
    adj = graph.adjacency()
    pos = np.asarray(cand.position, float)
    jrows = graph.index_of(joins)
    jlen = np.linalg.norm(graph.xyz[jrows] - pos, axis=1)
    static = csgraph.dijkstra(adj, directed=False, indices=src)[:, floor_rows]
    from_join = csgraph.dijkstra(adj, directed=False, indices=jrows)[:, floor_rows]   # J x T
    cost = interaction_cost(cand.label, cand.interaction_cost)
    # any path through the candidate enters by one join and leaves by another
    a = (from_join[:, np.searchsorted(floor_rows, src)].T + jlen).min(axis=1)   # source -> candidate
    b = (from_join + jlen[:, None]).min(axis=0)
    via = a[:, None] + cost + b[None, :]
    through = np.minimum(static, via)
    fresh = ~np.isfinite(static) & np.isfinite(through)
    both = np.isfinite(static)
    saving = np.subtract(static, through, out=np.zeros_like(static), where=both)
    if fresh.any():
        gain = unreachable_saving if unreachable_saving is not None else float(through[np.isfinite(through)].max())
        saving = np.where(fresh, gain, saving)
    return float(saving.mean())


def traversability_update(graph: NavGraph, candidates: Sequence[Candidate], navigable: np.ndarray,
                          resolution: float, origin: tuple[float, float], *,
                          verifier: MovabilityVerifier | None = None, efficiency: str | None = "kshell",
                          threshold: float | None = None, join_radius: float = 1.5,
                          id_start: int | None = None, pairs: int = 64, seed: int = 0,
                          min_probability: float | None = None) -> TraversabilityResult:
    """Insert, score, filter, verify and join candidates (module doc)."""
    if efficiency not in (None, "kshell", "detour"):
        raise PlannerInputError("efficiency", f"expected 'kshell', 'detour' or None, got {efficiency!r}")
    if verifier is not None and not isinstance(verifier, MovabilityVerifier):
        raise PlannerInputError("verifier", "must have an is_movable(candidate) -> bool method")
    if min_probability is not None and not 0 < min_probability <= 1:
        raise PlannerInputError("min_probability", f"must be in (0, 1] or None, got {min_probability!r}")
    navigable = np.asarray(navigable, bool)
    for i, c in enumerate(candidates):
        _validate(c, i)
    thr = DEFAULT_THRESHOLDS.get(efficiency, 0.0) if threshold is None else float(threshold)
    first = int(graph.ids.max()) + 1 if id_start is None and len(graph) else (id_start or 0)
    ids = np.arange(first, first + len(candidates), dtype=np.int64)
    if np.isin(ids, graph.ids).any():
        raise PlannerInputError("id_start", f"ids {first}..{first + len(candidates) - 1} clash with graph nodes")
    joins = [join_candidate(graph, c, navigable, resolution, origin, join_radius) for c in candidates]
    scores = np.full(len(candidates), np.nan)
    for i, (c, js) in enumerate(zip(candidates, joins)):
        if efficiency == "kshell":
            scores[i] = kshell_score(_with_candidates(graph, [c], [ids[i]], [js]), int(ids[i])) if len(js) else 0.0
        elif efficiency == "detour":
            scores[i] = detour_saving(graph, c, js, pairs=pairs, seed=seed)
    joined = np.array([len(js) > 0 for js in joins], bool)
    kept = joined & (scores >= thr) if efficiency else joined.copy()
    prob = np.where(kept, 1.0, np.nan)
    calls = 0
    if verifier is not None:
        for i in np.flatnonzero(kept):
            calls += 1
            prob[i] = movable_probability(verifier, candidates[i])
    confirmed = kept & (prob >= float(getattr(verifier, "threshold", 0.5)))
    passable = confirmed if min_probability is None else kept & (prob >= min_probability)
    sel = np.flatnonzero(passable)
    new_graph = _with_candidates(graph, [candidates[i] for i in sel], ids[sel].tolist(),
                                 [joins[i] for i in sel], prob[sel])
    return TraversabilityResult(new_graph, scores, kept, confirmed, calls, ids, joins, prob,
                                passable)
