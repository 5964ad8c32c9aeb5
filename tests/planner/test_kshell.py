from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from planner import NavGraph, PlannerInputError, hero_kshell_factor, kshell, kshell_iteration_factor
from planner.kshell import peel

# triangle 0-1-2 with a tail 2-3-4 (hand-peeled in the comments below)
TAIL = nx.Graph([(0, 1), (1, 2), (0, 2), (2, 3), (3, 4)])


def test_hand_peeled_triangle_with_tail():
    # round 1 (k=1): node 4; round 2 (k=1): node 3 (its degree fell to 1); round 3 (k=2): 0, 1, 2
    p = peel(TAIL)
    assert p.coreness.tolist() == [2, 2, 2, 1, 1]
    assert p.iteration.tolist() == [3, 3, 3, 2, 1]
    assert p.shell_iteration.tolist() == [1, 1, 1, 2, 1]
    assert p.shell_rounds.tolist() == [1, 1, 1, 2, 2]
    core, it = kshell(TAIL)
    assert core.tolist() == [2, 2, 2, 1, 1] and it.tolist() == [3, 3, 3, 2, 1]


def test_wang_factor_by_hand():
    # delta = ks (1 + n/m): 0-2: 2*(1+1/1)=4, node 3: 1*(1+2/2)=2, node 4: 1*(1+1/2)=1.5
    # own = delta*k: 8, 8, 12, 4, 1.5; KS-IF = own + sum of neighbours' own
    assert kshell_iteration_factor(TAIL) == pytest.approx([28, 28, 32, 17.5, 5.5])


def test_hero_factor_by_hand():
    # Hbar = mean H = 12/5 = 2.4; delta 0-2: 2*(1+3/2.4)=4.5, 3: 1+2/2.4, 4: 1+1/2.4
    d3, d4 = 1 + 2 / 2.4, 1 + 1 / 2.4
    own = [9, 9, 13.5, 2 * d3, d4]
    want = [9 + 9 + 13.5, 9 + 9 + 13.5, 13.5 + 9 + 9 + own[3], own[3] + 13.5 + d4, d4 + own[3]]
    assert hero_kshell_factor(TAIL) == pytest.approx(want)
    # max normalisation: Hbar = 3
    dmax = np.array([2 * 2, 2 * 2, 2 * 2, 1 + 2 / 3, 1 + 1 / 3])
    ownm = dmax * np.array([2, 2, 3, 2, 1])
    a = nx.to_numpy_array(TAIL, nodelist=range(5))
    assert hero_kshell_factor(TAIL, "max") == pytest.approx(ownm + a @ ownm)


def test_isolated_nodes_and_inputs():
    g = nx.Graph()
    g.add_nodes_from(range(3))
    g.add_edge(0, 1)
    core, it = kshell(g)
    assert core.tolist() == [1, 1, 0] and it.tolist() == [2, 2, 1]
    ng = NavGraph.from_arrays([10, 11, 12], np.eye(3), [0, 0, 0], [[10, 11], [11, 12]])
    assert kshell(ng)[0].tolist() == [1, 1, 1]
    assert kshell(nx.to_scipy_sparse_array(TAIL))[0].tolist() == [2, 2, 2, 1, 1]
    with pytest.raises(PlannerInputError, match="symmetric"):
        kshell(np.array([[0, 1], [0, 0]]))
    with pytest.raises(PlannerInputError, match="self loop"):
        kshell(np.array([[1, 0], [0, 0]]))
    with pytest.raises(PlannerInputError, match="normalisation"):
        hero_kshell_factor(TAIL, "median")
    assert len(kshell(nx.Graph())[0]) == 0


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 60), st.floats(0.0, 0.3), st.integers(0, 10_000))
def test_coreness_equals_networkx(n, p, seed):
    g = nx.gnp_random_graph(n, p, seed=seed)
    core, it = kshell(g)
    want = nx.core_number(g)
    assert core.tolist() == [want[v] for v in g.nodes]
    # rounds grow with coreness, and every shell's rounds are contiguous
    order = np.argsort(it, kind="stable")
    assert np.all(np.diff(core[order]) >= 0)


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 40), st.integers(1, 4), st.integers(0, 10_000))
def test_barabasi_albert_coreness(n, m, seed):
    if m >= n:
        m = n - 1
    g = nx.barabasi_albert_graph(n, m, seed=seed)
    want = nx.core_number(g)
    assert kshell(g)[0].tolist() == [want[v] for v in g.nodes]
