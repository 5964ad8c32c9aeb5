from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from planner import NavGraph, PlannerInputError


def square() -> NavGraph:
    # 0 (0,0) - 1 (3,0) - 2 (3,4) - 0 ; node 3 isolated on floor 1
    return NavGraph.from_arrays([0, 1, 2, 3], [[0, 0, 0], [3, 0, 0], [3, 4, 0], [0, 0, 3]],
                                [0, 0, 0, 1], [[0, 1], [1, 2], [2, 0], [1, 0]])


def test_from_arrays_defaults_and_dedup():
    g = square()
    assert len(g) == 4 and g.n_edges == 3          # (1, 0) repeats (0, 1)
    assert g.edge_length.tolist() == [3.0, 4.0, 5.0]
    assert g.edge_kind.tolist() == ["nav"] * 3
    assert g.kind.tolist() == ["free"] * 4 and g.object_id.tolist() == [-1] * 4
    assert np.isnan(g.interaction_cost).all() and np.isnan(g.clearance).all()
    assert g.degree().tolist() == [2, 2, 2, 0]


def test_bad_inputs_name_the_argument():
    with pytest.raises(PlannerInputError, match="^ids: node id 1 appears"):
        NavGraph.from_arrays([1, 1], np.zeros((2, 3)), [0, 0], [])
    with pytest.raises(PlannerInputError, match="^xyz"):
        NavGraph.from_arrays([1, 2], np.zeros((2, 2)), [0, 0], [])
    with pytest.raises(PlannerInputError, match="^edges: row 0 names node"):
        NavGraph.from_arrays([1, 2], np.zeros((2, 3)), [0, 0], [[1, 5]])
    with pytest.raises(PlannerInputError, match="self loop"):
        NavGraph.from_arrays([1, 2], np.zeros((2, 3)), [0, 0], [[1, 1]])
    with pytest.raises(PlannerInputError, match="^kind: position 1"):
        NavGraph.from_arrays([1, 2], np.zeros((2, 3)), [0, 0], [], kind=["free", "wall"])
    with pytest.raises(PlannerInputError, match="^lengths"):
        NavGraph.from_arrays([1, 2], np.zeros((2, 3)), [0, 0], [[1, 2]], lengths=[-1.0])


def test_networkx_round_trip():
    g = NavGraph.from_arrays([5, 7, 9], [[0, 0, 0], [1, 0, 0], [2, 0, 0]], [0, 0, 0], [[5, 7], [7, 9]],
                             lengths=[1.5, 1.0], edge_kind=["nav", "interacts"],
                             kind=["free", "interactive", "free"], object_id=[-1, 42, -1],
                             object_label=["", "carton", ""], interaction_cost=[np.nan, 2.5, np.nan],
                             clearance=[0.3, np.nan, 0.4])
    nxg = g.to_networkx()
    assert nxg.nodes[7]["kind"] == "interactive" and nxg.nodes[7]["object_label"] == "carton"
    assert nxg.edges[5, 7]["length"] == 1.5 and nxg.edges[7, 9]["kind"] == "interacts"
    back = NavGraph.from_networkx(nxg)
    for name in ("ids", "floor", "object_id", "edge_src", "edge_dst", "edge_length"):
        assert np.array_equal(getattr(back, name), getattr(g, name)), name
    assert np.array_equal(back.xyz, g.xyz) and back.kind.tolist() == g.kind.tolist()
    assert np.array_equal(back.clearance, g.clearance, equal_nan=True)
    with pytest.raises(PlannerInputError, match="integers"):
        NavGraph.from_networkx(nx.Graph([("a", "b")]))


def test_components_per_floor_and_stairs():
    g = square()
    assert [c.tolist() for c in g.components()] == [[0, 1, 2], [3]]
    assert [c.tolist() for c in g.components(floor=1)] == [[3]]
    j = g.join_floors([[0, 3]])
    assert [c.tolist() for c in j.components()] == [[0, 1, 2, 3]]
    assert j.edge_kind.tolist()[-1] == "stairs" and j.edge_length[-1] == 3.0
    assert len(j.components(floor=0)) == 1 and len(j.components(floor=1)) == 1
    with pytest.raises(PlannerInputError, match="pairs: row 0 joins two nodes of floor 0"):
        g.join_floors([[0, 1]])
    at = g.join_floors_at([[0.2, 0.1, 0.0, 0.1, 0.1, 2.9]])      # stair foot near 0, head near 3
    assert at.edges[-1].tolist() == [0, 3] and at.edge_kind[-1] == "stairs"
    assert repr(at) == "NavGraph(4 nodes (0 interactive), 4 edges, floors [0, 1])"


def test_merge_and_subgraph():
    a = square()
    b = NavGraph.from_arrays([10, 11], [[5, 5, 0], [6, 5, 0]], [0, 0], [[10, 11]])
    m = a.merge(b)
    assert len(m) == 6 and m.n_edges == 4
    with pytest.raises(PlannerInputError, match="in both graphs"):
        a.merge(a)
    s = m.subgraph(m.floor == 0)
    assert len(s) == 5 and s.n_edges == 4


def test_nearest_node_picks_floor_by_height():
    g = square()
    assert g.nearest_node((2.9, 0.2, 0.1)) == (1, pytest.approx(np.hypot(0.1, 0.2)))
    assert g.nearest_node((2.9, 0.2, 2.8))[0] == 3                 # nearer floor 1 by height
    with pytest.raises(PlannerInputError, match="no free node on floor 1"):
        g.nearest_node((0, 0, 3), reachable_only=True)              # node 3 has no edge
    assert g.nearest_node((0, 0, 3), floor=0)[0] == 0


def test_nearest_node_answers_each_restriction_on_its_own():
    """The candidates kept per (floor, kinds, reachable_only) are not narrowed by `among` or
    by another call's arguments."""
    g = square()
    only_2 = g.ids == 2
    for _ in range(2):
        assert g.nearest_node((0.1, 0.1, 0.0), among=only_2)[0] == 2
        assert g.nearest_node((0.1, 0.1, 0.0))[0] == 0
        assert g.nearest_node((0.1, 0.1, 0.0), reachable_only=True, among=~only_2)[0] == 0
        with pytest.raises(PlannerInputError, match="no free node on floor 0"):
            g.nearest_node((0.1, 0.1, 0.0), among=np.zeros(len(g), bool))
        with pytest.raises(PlannerInputError, match="no interactive node on floor 0"):
            g.nearest_node((0.1, 0.1, 0.0), kinds=("interactive",))
