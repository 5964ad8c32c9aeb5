"""K-shell decomposition with removal iterations, and the K-shell iteration factors.

Peeling is level-synchronous: in each round every node whose remaining degree is <= k (the
current shell) is removed at once; when no node qualifies, k rises to the smallest remaining
degree. A node's coreness k^s is the k of the round that removes it (equal to networkx
`core_number`); its `iteration` H^I is the global round number (1, 2, ... over all shells: the
HERO appendix-4 counting), its `shell_iteration` n(i) the round number within its shell and
`shell_rounds` m(i) the number of rounds its shell took (Wang et al. 2016).

Cost: each removed node's adjacency is touched once (O(m)); each shell also scans the remaining
nodes once for its first round, O(n * shells), where shells <= 1 + max degree (small on
navigation graphs).

Factors (k_i = degree, Gamma_i = neighbours):
  Wang 2016:  delta_i = k^s_i (1 + n(i) / m(i))
  HERO:       delta_i = k^s_i (1 + H^I_i / Hbar^I)
  KS^IF_i = delta_i k_i + sum_{j in Gamma_i} delta_j k_j
The paper writes Hbar^I without defining it. We take the mean of H^I over all nodes of G_t
(`normalisation="mean"`, the default): a bar is the paper's notation for a mean, and it makes
the factor independent of how many rounds the graph takes, so scores of candidates inserted
into graphs of different sizes stay comparable. `normalisation="max"` (the deepest round)
instead bounds 1 + H/Hbar to (1, 2] like Wang's n/m.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import networkx as nx
import numpy as np
from scipy import sparse

from .errors import PlannerInputError
from .navgraph import NavGraph


@dataclass
class Peeling:
    degree: np.ndarray           # degree in the input graph
    coreness: np.ndarray         # k^s
    iteration: np.ndarray        # H^I, global round (1-based)
    shell_iteration: np.ndarray  # n(i), round within the node's shell (1-based)
    shell_rounds: np.ndarray     # m(i), rounds of the node's shell
    adjacency: sparse.csr_matrix  # 0/1 pattern, node order of the input


def _pattern(x: Any) -> sparse.csr_matrix:
    """0/1 symmetric CSR of a NavGraph (row order), an nx.Graph (list(g.nodes) order) or a
    square sparse/dense adjacency."""
    if isinstance(x, NavGraph):
        a = x.adjacency()
    elif isinstance(x, nx.Graph):
        if x.is_directed():
            raise PlannerInputError("graph", "K-shell needs an undirected graph")
        index = {v: i for i, v in enumerate(x.nodes)}
        e = np.fromiter((index[v] for uv in x.edges() for v in uv), np.int64,
                        count=2 * x.number_of_edges()).reshape(-1, 2)
        n = len(index)
        a = sparse.csr_matrix((np.ones(2 * len(e)), (np.concatenate([e[:, 0], e[:, 1]]),
                                                     np.concatenate([e[:, 1], e[:, 0]]))), shape=(n, n))
    else:
        a = sparse.csr_matrix(x)
    if a.shape[0] != a.shape[1]:
        raise PlannerInputError("graph", f"adjacency must be square, got {a.shape}")
    a = sparse.csr_matrix(a, dtype=np.float64, copy=True)
    if a.diagonal().any():
        raise PlannerInputError("graph", f"self loop on node {int(np.flatnonzero(a.diagonal())[0])}")
    a.data[:] = 1.0
    a.eliminate_zeros()
    if (a != a.T).nnz:
        raise PlannerInputError("graph", "adjacency must be symmetric (undirected)")
    a.sort_indices()
    return a


def peel(x: Any) -> Peeling:
    """Level-synchronous K-shell peeling (see the module doc)."""
    a = _pattern(x)
    n = a.shape[0]
    indptr, indices = a.indptr, a.indices
    degree = np.diff(indptr).astype(np.int64)
    deg = degree.copy()
    alive = np.ones(n, bool)
    core, it, sit = (np.zeros(n, np.int64) for _ in range(3))
    k, rnd, srnd, left = 0, 0, 0, n
    frontier = np.zeros(0, np.int64)
    while left:
        if frontier.size == 0:          # new shell
            k = max(k, int(deg[alive].min()))
            frontier = np.flatnonzero(alive & (deg <= k))
            srnd = 0
        rnd += 1
        srnd += 1
        alive[frontier] = False
        core[frontier], it[frontier], sit[frontier] = k, rnd, srnd
        left -= frontier.size
        starts, counts = indptr[frontier], degree[frontier]
        offs = np.repeat(starts - np.cumsum(counts) + counts, counts) + np.arange(counts.sum())
        nb = indices[offs]
        nb = nb[alive[nb]]
        touched, drop = np.unique(nb, return_counts=True)
        deg[touched] -= drop
        frontier = touched[deg[touched] <= k]
    rounds = np.zeros(n, np.int64)
    if n:
        per_shell = np.zeros(core.max() + 1, np.int64)
        np.maximum.at(per_shell, core, sit)
        rounds = per_shell[core]
    return Peeling(degree, core, it, sit, rounds, a)


def kshell(x: Any) -> tuple[np.ndarray, np.ndarray]:
    """(coreness k^s, global removal iteration H^I) per node, in the input's node order."""
    p = peel(x)
    return p.coreness, p.iteration


def _factor(p: Peeling, delta: np.ndarray) -> np.ndarray:
    own = delta * p.degree
    return own + p.adjacency @ own


def kshell_iteration_factor(x: Any) -> np.ndarray:
    """Wang et al. 2016 KS-IF per node: delta_i = k^s_i (1 + n(i)/m(i))."""
    p = peel(x)
    if not len(p.degree):
        return np.zeros(0)
    return _factor(p, p.coreness * (1.0 + p.shell_iteration / np.maximum(p.shell_rounds, 1)))


def hero_kshell_factor(x: Any, normalisation: str = "mean") -> np.ndarray:
    """HERO KS^IF per node: delta_i = k^s_i (1 + H^I_i / Hbar^I); Hbar^I is the mean (default)
    or the max of H^I over all nodes (module doc says why)."""
    if normalisation not in ("mean", "max"):
        raise PlannerInputError("normalisation", f"expected 'mean' or 'max', got {normalisation!r}")
    p = peel(x)
    if not len(p.degree):
        return np.zeros(0)
    hbar = p.iteration.mean() if normalisation == "mean" else p.iteration.max()
    return _factor(p, p.coreness * (1.0 + p.iteration / hbar))
