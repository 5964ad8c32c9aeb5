from __future__ import annotations

import math
import time

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from planner import NavGraph, PlanDeadline, PlannerInputError, plan
from planner.costs import expected_cost, interaction_cost


def shortcut_graph(labels=("carton",), costs=(np.nan,), movability=None) -> NavGraph:
    """0 (0,0) and 1 (10,0) joined by a 20 m detour 0-2-3-1 via y=5, and by a 10 m line through
    obstacles placed in series on y=0 (ids 100, 101, ... at x = 10 i / (k+1))."""
    k = len(labels)
    ids = [0, 1, 2, 3] + [100 + i for i in range(k)]
    xyz = [[0, 0, 0], [10, 0, 0], [0, 5, 0], [10, 5, 0]] + [[10 * (i + 1) / (k + 1), 0, 0] for i in range(k)]
    chain = [0] + [100 + i for i in range(k)] + [1]
    edges = [[0, 2], [2, 3], [3, 1]] + [[a, b] for a, b in zip(chain[:-1], chain[1:])]
    return NavGraph.from_arrays(ids, xyz, np.zeros(len(ids)), edges,
                                kind=["free"] * 4 + ["interactive"] * k,
                                object_id=[-1] * 4 + [7 + i for i in range(k)],
                                object_label=[""] * 4 + list(labels),
                                interaction_cost=[np.nan] * 4 + list(costs),
                                movability=None if movability is None else [np.nan] * 4 + list(movability))


def test_moving_a_carton_beats_the_detour():
    g = shortcut_graph()
    r = plan(g, 0, 1)
    assert r.reachable and r.node_ids == [0, 100, 1]
    assert r.length == pytest.approx(10.0) and r.cost == pytest.approx(10.0 + 1.5)
    assert [(i.object_id, i.label, i.cost, i.node_id) for i in r.interactions] == [(7, "carton", 1.5, 100)]
    assert r.interactions[0].position.tolist() == [5.0, 0.0, 0.0]
    assert r.waypoints.tolist() == [[0, 0, 0], [5, 0, 0], [10, 0, 0]]
    assert r.start_snap == 0.0 and r.goal_snap == 0.0


@pytest.mark.parametrize("options", [dict(interactive=False), dict(max_interactions=0),
                                     dict(forbidden_categories=["Cartons"]), dict(cost_scale=7.0),
                                     dict(interaction_costs={7: 10.5})])
def test_options_that_force_the_detour(options):
    r = plan(shortcut_graph(), 0, 1, **options)
    assert r.node_ids == [0, 2, 3, 1] and r.length == pytest.approx(20.0)
    assert r.cost == pytest.approx(20.0) and r.interactions == []


def test_cost_scale_and_override_still_worth_it():
    assert plan(shortcut_graph(), 0, 1, cost_scale=6.0).cost == pytest.approx(19.0)
    assert plan(shortcut_graph(), 0, 1, interaction_costs={7: 9.5}).cost == pytest.approx(19.5)
    own = shortcut_graph(costs=(4.0,))
    assert plan(own, 0, 1).cost == pytest.approx(14.0)                 # node's own cost wins the default
    assert plan(own, 0, 1, interaction_costs={7: 0.0}).cost == pytest.approx(10.0)


def test_doubtful_obstacle_costs_its_cost_over_p():
    # a carton movable with P = 0.25 costs 1.5 / 0.25 = 6 m: still worth it against a 10 m detour
    r = plan(shortcut_graph(movability=(0.25,)), 0, 1)
    assert r.node_ids == [0, 100, 1] and r.cost == pytest.approx(16.0)
    assert r.interactions[0].cost == pytest.approx(6.0)
    # at P = 0.1 it costs 15 m, more than the detour saves: the plan goes round
    assert plan(shortcut_graph(movability=(0.1,)), 0, 1).node_ids == [0, 2, 3, 1]
    # P = 1 or unknown (NaN) is the certain cost
    assert plan(shortcut_graph(movability=(1.0,)), 0, 1).cost == pytest.approx(11.5)
    assert plan(shortcut_graph(movability=(np.nan,)), 0, 1).cost == pytest.approx(11.5)
    with pytest.raises(PlannerInputError, match="movability"):
        shortcut_graph(movability=(1.5,))


def test_goal_radius_takes_the_cheapest_waypoint_near_enough():
    """Goal (10, 1): waypoint 1 (10, 0) is 1 m from it, 11.5 m away with the carton moved or
    20 m around; waypoint 5 (9, 1.5) is 1.1 m from it and 10.1 m away along y = 1."""
    g = shortcut_graph().merge(NavGraph.from_arrays([4, 5], [[0, 1, 0], [9, 1.5, 0]], [0, 0], [[4, 5]]))
    g = g.add_edges([[0, 4]])
    goal = (10.0, 1.0, 0.0)
    assert plan(g, 0, goal).node_ids == [0, 100, 1]                              # the nearest
    r = plan(g, 0, goal, goal_radius=1.2)
    assert r.node_ids == [0, 4, 5] and r.goal_snap == pytest.approx(np.hypot(1, 0.5))
    assert plan(g, 0, goal, goal_radius=1.1).node_ids == [0, 100, 1]             # 5 is too far
    assert plan(g, 0, goal, goal_radius=0.5).node_ids == [0, 100, 1]             # none near: nearest
    with pytest.raises(PlannerInputError, match="goal_radius"):
        plan(g, 0, goal, goal_radius=-1.0)


def test_expected_cost():
    assert expected_cost(2.0, 0.5) == 4.0 and expected_cost(2.0, math.nan) == 2.0
    assert expected_cost(2.0, 0.0) == pytest.approx(2000.0)          # floored, finite
    with pytest.raises(ValueError, match="0..1"):
        expected_cost(2.0, -0.1)


def test_max_interactions_counts_obstacles_in_series():
    g = shortcut_graph(labels=("ball", "ball"), costs=(np.nan, np.nan))   # 10 m + 2 x 0.5
    assert plan(g, 0, 1).node_ids == [0, 100, 101, 1]
    assert plan(g, 0, 1, max_interactions=2).cost == pytest.approx(11.0)
    for heuristic in (True, False):
        r = plan(g, 0, 1, max_interactions=1, heuristic=heuristic)
        assert r.node_ids == [0, 2, 3, 1], heuristic


def test_points_snap_to_the_nearest_reachable_waypoint():
    g = shortcut_graph().merge(NavGraph.from_arrays([50, 51], [[9, -1, 0], [9, -2, 0]], [0, 0], [[50, 51]]))
    r = plan(g, (0.3, -0.4, 0.2), (9.2, -0.9, 0.0))
    # the goal point is nearest to 50, but 50 cannot be reached: snap to 1 instead
    assert r.reachable and r.node_ids[0] == 0 and r.node_ids[-1] == 1
    assert r.start_snap == pytest.approx(0.5) and r.goal_snap == pytest.approx(math.hypot(0.8, 0.9))
    assert plan(g, 50, 1).reachable is False


def test_unreachable_is_an_answer():
    g = shortcut_graph().merge(NavGraph.from_arrays([50, 51], [[20, 0, 0], [21, 0, 0]], [0, 0], [[50, 51]]))
    r = plan(g, 0, 51)
    assert not r.reachable and math.isinf(r.length) and r.node_ids == [] and r.waypoints.shape == (0, 3)
    assert "not connected" in r.message
    blocked = shortcut_graph()
    blocked = blocked.subgraph(~np.isin(blocked.ids, [2]))            # only the carton line is left
    assert plan(blocked, 0, 1).reachable and not plan(blocked, 0, 1, interactive=False).reachable
    # a point goal on a floor the start cannot reach at all: snapped there, answered unreachable
    upper = g.merge(NavGraph.from_arrays([60, 61], [[0, 0, 3], [1, 0, 3]], [1, 1], [[60, 61]]))
    far = plan(upper, 0, (0.9, 0.2, 3.0))
    assert not far.reachable and far.goal_snap == pytest.approx(np.hypot(0.1, 0.2))


def test_bad_input_names_the_argument():
    g = shortcut_graph()
    for kwargs, arg in [(dict(start=999, goal=1), "start"), (dict(start=0, goal="x"), "goal"),
                        (dict(start=0, goal=(1, 2)), "goal"), (dict(start=0, goal=1, cost_scale=-1), "cost_scale"),
                        (dict(start=0, goal=1, max_interactions=-2), "max_interactions"),
                        (dict(start=0, goal=1, forbidden_categories="carton"), "forbidden_categories"),
                        (dict(start=0, goal=1, interaction_costs={7: math.nan}), "interaction_costs")]:
        with pytest.raises(PlannerInputError) as err:
            plan(g, **kwargs)
        assert err.value.argument == arg
    with pytest.raises(PlannerInputError, match="graph"):
        plan(nx.Graph(), 0, 1)


def test_deadline(monkeypatch):
    g = grid_graph(30, 0)
    with pytest.raises(PlanDeadline, match="before"):
        plan(g, 0, len(g) - 1, deadline=time.monotonic() - 1.0)
    assert plan(g, 0, len(g) - 1, deadline=time.monotonic() + 60).reachable
    # a clock that jumps 1 s per reading: the check before the search passes, the one inside
    # fails (a fresh graph: the path just found is kept, and would be answered without a search)
    g = grid_graph(30, 0)
    clock = iter(range(10**6))
    monkeypatch.setattr(time, "monotonic", lambda: float(next(clock)))
    with pytest.raises(TimeoutError, match="expansions"):
        plan(g, 0, len(g) - 1, deadline=1.5)


def test_a_path_between_the_same_nodes_is_searched_once(monkeypatch):
    """Points that snap to the same nodes (a robot replanning from where it stands) get the
    path found the first time, with their own snap distances; other options search anew."""
    import planner.paths as paths
    g = grid_graph(12, 3)
    first = plan(g, (0.1, 0.2, 0.0), (10.9, 11.1, 0.0))
    searched = []
    real = paths._astar
    monkeypatch.setattr(paths, "_astar", lambda *a: searched.append(a[1:3]) or real(*a))
    again = plan(g, (-0.1, 0.1, 0.0), (11.0, 10.8, 0.0))
    assert searched == [] and again.node_ids == first.node_ids
    assert again.cost == first.cost and again.waypoints.tolist() == first.waypoints.tolist()
    assert again.start_snap != first.start_snap and again.goal_snap != first.goal_snap
    static = plan(g, (0.1, 0.2, 0.0), (10.9, 11.1, 0.0), interactive=False)
    assert len(searched) == 1 and static.reachable
    monkeypatch.setattr(paths, "_CHAINS", 2)      # bounded: a full store starts over
    for goal in (5, 6, 7):
        plan(g, 0, goal)
    assert len(paths._search_graph(g, True, 1, frozenset(), 1.0, {}).chains) <= 2


def grid_graph(side: int, seed: int, interactive_share: float = 0.0) -> NavGraph:
    """side x side grid with jittered nodes, diagonals at random, some nodes interactive."""
    rng = np.random.default_rng(seed)
    n = side * side
    xy = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="xy"), -1).reshape(-1, 2).astype(float)
    xy += rng.uniform(-0.3, 0.3, xy.shape)
    idx = np.arange(n).reshape(side, side)
    edges = [np.stack([idx[:, :-1].ravel(), idx[:, 1:].ravel()], 1),
             np.stack([idx[:-1, :].ravel(), idx[1:, :].ravel()], 1)]
    diag = np.stack([idx[:-1, :-1].ravel(), idx[1:, 1:].ravel()], 1)
    edges.append(diag[rng.random(len(diag)) < 0.3])
    e = np.concatenate(edges)
    e = e[rng.random(len(e)) < 0.9]                                 # some walls
    inter = rng.random(n) < interactive_share
    labels = rng.choice(["carton", "ball", "screen", "trolley"], n)
    return NavGraph.from_arrays(np.arange(n), np.column_stack([xy, np.zeros(n)]), np.zeros(n), e,
                                kind=np.where(inter, "interactive", "free"),
                                object_id=np.where(inter, np.arange(n), -1),
                                object_label=np.where(inter, labels, ""))


def nx_cost(g: NavGraph, s: int, t: int, **options) -> float:
    """Reference: networkx Dijkstra with the node-entry cost folded into the edge weight."""
    h = g.to_networkx()
    forbidden = set(options.get("forbidden_categories", ()))
    if not options.get("interactive", True):
        h.remove_nodes_from([v for v, d in h.nodes(data=True) if d["kind"] == "interactive"])
    h.remove_nodes_from([v for v, d in h.nodes(data=True) if d["object_label"] in forbidden])
    scale = options.get("cost_scale", 1.0)

    def cost(v):
        d = h.nodes[v]
        return scale * interaction_cost(d["object_label"]) if d["kind"] == "interactive" else 0.0
    try:
        return nx.dijkstra_path_length(h, s, t, weight=lambda u, v, d: d["length"] + cost(v)) + cost(s)
    except (nx.NetworkXNoPath, nx.NodeNotFound):
        return math.inf


@settings(max_examples=40, deadline=None)
@given(st.integers(3, 12), st.integers(0, 10_000), st.floats(0.0, 0.4),
       st.sampled_from([{}, {"interactive": False}, {"cost_scale": 3.0}, {"forbidden_categories": ("ball",)}]))
def test_astar_equals_dijkstra_equals_networkx(side, seed, share, options):
    g = grid_graph(side, seed, share)
    rng = np.random.default_rng(seed)
    free = np.flatnonzero(g.kind == "free")
    if len(free) < 2:
        return
    s, t = (int(x) for x in rng.choice(free, 2, replace=False))
    a = plan(g, s, t, heuristic=True, **options)
    d = plan(g, s, t, heuristic=False, **options)
    want = nx_cost(g, s, t, **options)
    assert a.reachable == d.reachable == math.isfinite(want)
    if a.reachable:
        assert a.cost == pytest.approx(want, rel=1e-9) and d.cost == pytest.approx(want, rel=1e-9)
        # the reported cost is the path's own length plus its obstacles
        steps = np.linalg.norm(np.diff(a.waypoints, axis=0), axis=1).sum()
        assert a.length == pytest.approx(steps)
        assert a.cost == pytest.approx(a.length + sum(i.cost for i in a.interactions))
        assert [i.node_id for i in a.interactions] == [v for v in a.node_ids if g.kind[v] == "interactive"]


@settings(max_examples=25, deadline=None)
@given(st.integers(3, 9), st.integers(0, 10_000), st.integers(0, 3))
def test_max_interactions_is_respected_and_optimal(side, seed, k):
    g = grid_graph(side, seed, 0.35)
    free = np.flatnonzero(g.kind == "free")
    if len(free) < 2:
        return
    s, t = int(free[0]), int(free[-1])
    capped = plan(g, s, t, max_interactions=k)
    dij = plan(g, s, t, max_interactions=k, heuristic=False)
    assert capped.reachable == dij.reachable
    if capped.reachable:
        assert len(capped.interactions) <= k
        assert capped.cost == pytest.approx(dij.cost)
        assert capped.cost >= plan(g, s, t).cost - 1e-9             # a cap never helps
