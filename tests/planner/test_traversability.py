from __future__ import annotations

import numpy as np
import pytest

from planner_floors import RES, two_rooms
from planner import (Candidate, PlannerInputError, detour_saving, plan, traversability_update,
                     voronoi_graph)
from planner.render import render
from planner.traversability import join_candidate, line_of_sight


class LabelVerifier:
    """Test double of a VLM verifier: a fixed answer per label, counting its calls."""

    def __init__(self, movable: set[str]) -> None:
        self.movable, self.seen = movable, []

    def is_movable(self, candidate: Candidate) -> bool:
        self.seen.append(candidate.object_id)
        return candidate.label in self.movable


@pytest.fixture(scope="module")
def scene():
    """Two rooms whose 0.8 m door is blocked by a carton; a wardrobe stands in a corner of room
    A, a box in room B's corner beyond the end of a ridge."""
    m = two_rooms(blocked_door=True)
    m[60:76, 10:22] = False                       # wardrobe: x 0.5-1.1, y 3.0-3.8 (blocked in the mask)
    g = voronoi_graph(m, RES, (0.0, 0.0))
    door = Candidate(7, np.array([4.3, 2.2, 0.0]), np.array([0.1, 0.4]), "carton")
    wardrobe = Candidate(8, np.array([0.8, 3.4, 0.0]), np.array([0.3, 0.4]), "wardrobe")
    corner = Candidate(9, np.array([8.3, 0.3, 0.0]), np.array([0.1, 0.1]), "box")
    return m, g, [door, wardrobe, corner]


def test_insertion_joins_both_sides_with_line_of_sight(scene):
    m, g, (door, wardrobe, corner) = scene
    assert len(g.components()) == 2
    js = join_candidate(g, door, m, RES, (0, 0), join_radius=1.5)
    sides = np.sign(g.xyz[g.index_of(js), 0] - 4.3)
    assert {-1.0, 1.0} <= set(sides.tolist())
    assert len(join_candidate(g, corner, m, RES, (0, 0), join_radius=1.5)) == 1   # one direction only
    # the wall blocks sight from room A to room B except through the (candidate's) door cells
    assert not line_of_sight((3.0, 1.0), (5.5, 1.0), m, RES, (0, 0))
    assert line_of_sight((3.5, 2.2), (5.0, 2.2), m, RES, (0, 0), door)
    assert not line_of_sight((3.5, 2.2), (5.0, 2.2), m, RES, (0, 0))


def test_detour_saving_by_hand():
    # a 3-node line 0-1-2 (1 m steps) and node 3 at (2, 1), reachable only via 0-...: a candidate
    # at (1, 1) between 0's neighbour... keep it exact: square 0(0,0) 1(1,0) 2(1,1)... use a U:
    # 0 (0,0) - 1 (0,2) - 2 (2,2) - 3 (2,0); candidate at (1,0) joined to 0 and 3
    from planner import NavGraph
    g = NavGraph.from_arrays([0, 1, 2, 3], [[0, 0, 0], [0, 2, 0], [2, 2, 0], [2, 0, 0]], [0] * 4,
                             [[0, 1], [1, 2], [2, 3]])
    c = Candidate(5, np.array([1.0, 0.0, 0.0]), np.array([0.2, 0.2]), "ball")   # cost 0.5
    s = detour_saving(g, c, np.array([0, 3]), pairs=4)
    # pairs (s, t) over all 4 x 4: only 0<->3 improve: 6 -> 2.5 (saving 3.5), 0<->2: 4 vs 2.5+2: none,
    # 1<->3: 4 vs 2+2.5: none -> mean = 2 * 3.5 / 16
    assert s == pytest.approx(7.0 / 16)
    assert detour_saving(g, c, np.array([], np.int64)) == 0.0


def test_update_filters_then_verifies(scene, png_dir):
    m, g, cands = scene
    verifier = LabelVerifier({"carton", "box"})
    r = traversability_update(g, cands, m, RES, (0.0, 0.0), verifier=verifier, efficiency="detour")
    # the door carton reconnects the rooms: big saving; the wardrobe and the corner box save nothing
    assert r.scores[0] > 1.0 and r.scores[1] == pytest.approx(0.0, abs=1e-6) and r.scores[2] == 0.0
    assert r.kept_by_efficiency.tolist() == [True, False, False]
    assert r.verifier_calls == 1 and verifier.seen == [7]
    assert r.confirmed.tolist() == [True, False, False]
    inter = r.graph.kind == "interactive"
    assert inter.sum() == 1 and r.graph.object_id[inter].tolist() == [7]
    assert set(r.graph.edge_kind[np.isin(r.graph.edge_src, r.node_ids[0]) |
                                 np.isin(r.graph.edge_dst, r.node_ids[0])].tolist()) == {"interacts"}
    assert len(r.graph.components()) == 1
    moved = plan(r.graph, (1.0, 1.0, 0.0), (7.5, 1.0, 0.0))
    assert moved.reachable and [i.object_id for i in moved.interactions] == [7]
    assert not plan(r.graph, (1.0, 1.0, 0.0), (7.5, 1.0, 0.0), interactive=False).goal_snap < 3.0
    render(m, RES, (0, 0), graph=r.graph, paths=[(moved, "magenta")], title="door carton").savefig(
        png_dir / "traversability.png")


def test_kshell_filter_ranks_the_bridge_above_the_dead_end(scene):
    m, g, cands = scene
    r = traversability_update(g, cands, m, RES, (0.0, 0.0), efficiency="kshell")
    assert r.scores[0] > 0.9 and r.scores[2] < 0.3        # bridge vs a leaf at a ridge's end
    assert r.kept_by_efficiency[0] and not r.kept_by_efficiency[2]
    assert r.verifier_calls == 0 and r.confirmed.tolist() == r.kept_by_efficiency.tolist()
    none = traversability_update(g, cands, m, RES, (0.0, 0.0), efficiency=None,
                                 verifier=LabelVerifier({"carton"}))
    assert np.isnan(none.scores).all() and none.verifier_calls == 3    # SF alone asks about all
    assert none.confirmed.tolist() == [True, False, False]


class ScoreVerifier(LabelVerifier):
    """A verifier with a probability: P(movable) per label (0 for unknown ones)."""

    threshold = 0.5

    def __init__(self, p: dict[str, float]) -> None:
        super().__init__(set())
        self.p = p

    def score(self, candidate: Candidate) -> float:
        self.seen.append(candidate.object_id)
        return self.p.get(candidate.label, 0.0)


def test_doubtful_candidate_stays_passable_at_its_expected_cost(scene):
    m, g, cands = scene
    hard = traversability_update(g, cands, m, RES, (0.0, 0.0), efficiency=None,
                                 verifier=ScoreVerifier({"carton": 0.2, "box": 0.9}))
    # the hard verdict (P >= 0.5) drops the door carton: the rooms stay apart
    assert hard.confirmed.tolist() == [False, False, True]
    assert hard.passable.tolist() == [False, False, True]
    assert not plan(hard.graph, (1.0, 1.0, 0.0), (7.5, 1.0, 0.0)).goal_snap < 3.0
    soft = traversability_update(g, cands, m, RES, (0.0, 0.0), efficiency=None,
                                 verifier=ScoreVerifier({"carton": 0.2, "box": 0.9}),
                                 min_probability=0.1)
    assert soft.verifier_calls == 3 and soft.probability.tolist() == [0.2, 0.0, 0.9]
    assert soft.confirmed.tolist() == [False, False, True]         # the verdict is unchanged
    assert soft.passable.tolist() == [True, False, True]           # the wardrobe (P 0) is not
    inter = soft.graph.kind == "interactive"
    assert sorted(zip(soft.graph.object_id[inter].tolist(), soft.graph.movability[inter].tolist())
                  ) == [(7, 0.2), (9, 0.9)]
    # the blocked door is worth trying: the only way, at 1.5 / 0.2 = 7.5 m
    moved = plan(soft.graph, (1.0, 1.0, 0.0), (7.5, 1.0, 0.0))
    assert moved.goal_snap < 0.5 and [(i.object_id, i.cost) for i in moved.interactions] == [(7, 7.5)]
    with pytest.raises(PlannerInputError, match="min_probability"):
        traversability_update(g, cands, m, RES, (0.0, 0.0), min_probability=0.0)


def test_polygon_footprint():
    tri = Candidate(1, np.array([1.0, 1.0, 0.0]), np.array([[0.5, 0.5], [1.5, 0.5], [1.0, 1.5]]), "chair")
    assert tri.contains(np.array([[1.0, 0.8], [0.6, 1.4], [1.0, 1.49]])).tolist() == [True, False, True]
    assert tri.radius() == pytest.approx(np.hypot(0.5, 0.5))
    box = Candidate(2, np.array([1.0, 1.0, 0.0]), np.array([0.2, 0.1]), "box")
    assert box.contains(np.array([[1.2, 1.1], [1.21, 1.0]])).tolist() == [True, False]


def test_bad_candidates(scene):
    m, g, _ = scene
    with pytest.raises(PlannerInputError, match="candidate 0"):
        traversability_update(g, [Candidate(1, np.array([1.0, 2.0]), np.array([0.1, 0.1]), "box")],
                              m, RES, (0, 0))
    with pytest.raises(PlannerInputError, match="efficiency"):
        traversability_update(g, [], m, RES, (0, 0), efficiency="pagerank")
    with pytest.raises(PlannerInputError, match="id_start"):
        traversability_update(g, [Candidate(1, np.zeros(3), np.array([0.1, 0.1]), "box")], m, RES,
                              (0, 0), id_start=int(g.ids[0]))
