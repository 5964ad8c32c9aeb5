from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from planner_floors import RES, two_rooms
from planner import (Candidate, NavGraph, approach_goal, goal_links, plan, raster_start_links,
                     refine_path, start_links, traversability_update, voronoi_graph)
from planner.refine import blocked_grid, path_is_free
from planner.render import render

ORIGIN = (0.0, 0.0)


def check(refined, coarse, occupancy, radius=0.2, free=()):
    """The two promises: never longer than coarse (+2% + 5 cm), never in a blocked cell."""
    if refined.refine_failed:
        assert np.array_equal(refined.waypoints, coarse.waypoints) and not refined.refined
        return
    assert refined.refined and refined.node_ids == coarse.node_ids
    assert refined.length <= coarse.length * 1.02 + 0.05
    blocked = blocked_grid(occupancy, RES, ORIGIN, radius, free)
    assert path_is_free(refined.waypoints[:, :2], blocked, RES, ORIGIN)
    # denser than the checker itself: every centimetre of the refined path in a free cell
    w = refined.waypoints[:, :2]
    for a, b in zip(w[:-1], w[1:]):
        t = np.linspace(0, 1, max(2, int(np.linalg.norm(b - a) / 0.01) + 1))[:, None]
        p = a + t * (b - a)
        rc = np.floor(p[:, ::-1] / RES).astype(int)
        assert not blocked[rc[:, 0], rc[:, 1]].any()
    assert np.allclose(refined.waypoints[[0, -1]], coarse.waypoints[[0, -1]])
    assert refined.cost == pytest.approx(coarse.cost - coarse.length + refined.length)


def test_refined_path_is_shorter_and_free(png_dir):
    m = two_rooms()
    m[18:30, 20:40] = False                           # a table in room A, 0.7 m from the wall
    g = voronoi_graph(m, RES, ORIGIN)
    coarse = plan(g, (0.8, 0.6, 0.0), (8.0, 3.8, 0.0))
    refined = refine_path(coarse, ~m, RES, ORIGIN, robot_radius=0.2, time_limit=1.0)
    assert refined.refined and not refined.refine_failed
    assert refined.length < coarse.length - 0.5       # zig-zag along ridges straightened
    check(refined, coarse, ~m)
    render(m, RES, ORIGIN, graph=g, paths=[(coarse, "magenta"), (refined, "cyan")],
           title="OMPL refinement").savefig(png_dir / "refine.png")


def test_path_through_a_moved_obstacle():
    m = two_rooms(blocked_door=True)
    g = voronoi_graph(m, RES, ORIGIN)
    door = Candidate(7, np.array([4.3, 2.2, 0.0]), np.array([0.1, 0.4]), "carton")
    upd = traversability_update(g, [door], m, RES, ORIGIN, efficiency=None)
    coarse = plan(upd.graph, (1.0, 1.0, 0.0), (7.5, 1.0, 0.0))
    assert [i.object_id for i in coarse.interactions] == [7]
    # without freeing the carton's footprint the path must fail (it goes through the wall cells)
    failed = refine_path(coarse, ~m, RES, ORIGIN, time_limit=0.3)
    assert failed.refine_failed and "refinement failed" in failed.message
    assert np.array_equal(failed.waypoints, coarse.waypoints)
    ok = refine_path(coarse, ~m, RES, ORIGIN, free_footprints=[door], time_limit=1.0)
    check(ok, coarse, ~m, free=[door])
    assert ok.refined


def test_unreachable_and_multi_floor_results_pass_through():
    m = two_rooms()
    g = voronoi_graph(m, RES, ORIGIN)
    r = plan(g, 0, 1)
    lifted = r.__class__(**{**r.__dict__, "waypoints": r.waypoints + np.array([0, 0, 1.0]) *
                            np.arange(len(r.waypoints))[:, None]})
    if len(r.waypoints) > 1:
        assert refine_path(lifted, ~m, RES, ORIGIN).refine_failed
    from planner import PathResult
    nothing = PathResult(False, np.inf, np.inf, np.zeros((0, 3)), [], [], 0.0, 0.0)
    assert refine_path(nothing, ~m, RES, ORIGIN) is nothing
    from planner import PlannerInputError
    for bad in (dict(robot_radius=-0.1), dict(time_limit=0.0), dict(corridor=float("nan"))):
        with pytest.raises(PlannerInputError, match=next(iter(bad))):
            refine_path(r, ~m, RES, ORIGIN, **bad)


def _room_with_boxes(rng: np.random.Generator) -> np.ndarray:
    """A free 80 x 80 room (walls at the border) with one to four random boxes in it."""
    m = np.zeros((80, 80), bool)
    m[2:78, 2:78] = True
    for _ in range(rng.integers(1, 5)):
        r, c = rng.integers(8, 60, 2)
        h, w = rng.integers(4, 14, 2)
        m[r:r + h, c:c + w] = False
    return m


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 10_000))
def test_refined_paths_are_valid(seed):
    rng = np.random.default_rng(seed)
    m = _room_with_boxes(rng)
    g = voronoi_graph(m, RES, ORIGIN)
    if len(g) < 2:
        return
    comp = g.components()[0]
    s, t = (int(x) for x in rng.choice(comp, 2, replace=False)) if len(comp) > 1 else (comp[0], comp[0])
    coarse = plan(g, s, t)
    refined = refine_path(coarse, ~m, RES, ORIGIN, robot_radius=0.15, time_limit=0.3)
    check(refined, coarse, ~m, radius=0.15)


def test_a_seed_makes_the_refinement_repeat():
    # a room with boxes: OMPL's simplifier shortcuts the coarse path at random
    rng = np.random.default_rng(1)
    m = _room_with_boxes(rng)
    g = voronoi_graph(m, RES, ORIGIN)
    s, t = (int(x) for x in rng.choice(g.components()[0], 2, replace=False))
    coarse = plan(g, s, t)
    runs = []
    for seed in (5, None, 5, None, 5, 6):
        out = refine_path(coarse, ~m, RES, ORIGIN, robot_radius=0.15, time_limit=1.0, seed=seed)
        check(out, coarse, ~m, radius=0.15)
        runs.append(out.waypoints)
    assert np.array_equal(runs[0], runs[2]) and np.array_equal(runs[0], runs[4])
    assert not np.array_equal(runs[0], runs[5])       # the seed chooses the draws
    from planner import PlannerInputError
    for bad in (-1, 1.5):
        with pytest.raises(PlannerInputError, match="seed"):
            refine_path(coarse, ~m, RES, ORIGIN, seed=bad)


def test_approach_goes_from_the_last_waypoint_up_to_the_object():
    """A 5 x 5 m room (0.05 m cells) with a desk at x, y in [4, 5]: a path ending at (1, 1) goes
    on along the diagonal towards the desk's centre until the robot (r = 0.2) touches it."""
    occ = np.zeros((100, 100), np.uint8)
    occ[80:100, 80:100] = 1                                   # the desk, against two walls
    coarse = plan(NavGraph.from_arrays([0, 1], [[0.5, 0.5, 0], [1.0, 1.0, 0]], [0, 0], [[0, 1]]),
                  0, 1)
    r = approach_goal(coarse, (4.5, 4.5, 0.0), occ, RES, (0.0, 0.0), robot_radius=0.2)
    end = r.waypoints[-1]
    assert len(r.waypoints) == 3 and end[2] == 0.0
    assert np.allclose(end[0], end[1]) and 3.75 < end[0] < 4.0            # stops at the desk
    assert r.length == pytest.approx(coarse.length + np.hypot(end[0] - 1, end[1] - 1))
    assert path_is_free(r.waypoints[:, :2], blocked_grid(occ, RES, (0, 0), 0.2), RES, (0, 0))
    # a free goal is reached exactly; a desk moved away frees the way to its centre
    assert approach_goal(coarse, (3.0, 2.0, 0.0), occ, RES, (0, 0)).waypoints[-1].tolist() == [3.0, 2.0, 0.0]
    freed = approach_goal(coarse, (4.5, 4.5, 0.0), occ, RES, (0, 0),
                          free_footprints=[np.array([[4, 4], [5, 4], [5, 5], [4, 5]])])
    assert freed.waypoints[-1].tolist() == [4.5, 4.5, 0.0]
    # a wall right in front: nothing to add
    occ[:, 22:24] = 1
    assert approach_goal(coarse, (4.5, 4.5, 0.0), occ, RES, (0, 0)).waypoints.shape == (2, 3)


def test_start_links_are_the_nodes_in_sight_within_reach():
    """A 5 x 5 m room with a wall at x = 2.5 (a gap above y = 4): from (1, 1) the robot sees
    the node 1 m east, not the one behind the wall, not the one 3.5 m north (beyond reach);
    an interactive node inside its own (occupied) box is in sight only with that box given;
    an unknown band (255) blocks unless the caller counts it free; a start inside the
    inflated wall joins nothing."""
    occ = np.zeros((100, 100), np.uint8)
    occ[0:80, 50:52] = 1                                   # the wall, x 2.5-2.6, y 0-4
    occ[45:55, 36:44] = 1                                  # a carton, x 1.8-2.2, y 2.25-2.75
    g = NavGraph.from_arrays([0, 1, 2, 3], [[2.0, 1.0, 0], [4.0, 1.0, 0], [1.0, 4.5, 0],
                                            [2.0, 2.5, 0]], [0] * 4, [[0, 3]],
                             kind=["free", "free", "free", "interactive"], object_id=[-1, -1, -1, 7])
    box = {7: np.array([[1.8, 2.25], [2.2, 2.75]])}
    rows, dist = start_links(g, (1.0, 1.0, 0.0), occ, RES, ORIGIN, reach=3.0, footprints=box)
    assert g.ids[rows].tolist() == [0, 3] and dist == pytest.approx([1.0, np.hypot(1.0, 1.5)])
    assert g.ids[start_links(g, (1.0, 1.0, 0.0), occ, RES, ORIGIN)[0]].tolist() == [0]
    assert g.ids[start_links(g, (1.0, 1.0, 0.0), occ, RES, ORIGIN, reach=4.0)[0]].tolist() == [0, 2]
    band = occ.copy()
    band[:, 28:32] = 255                                   # unknown, x 1.4-1.6
    assert not len(start_links(g, (1.0, 1.0, 0.0), band, RES, ORIGIN)[0])
    free = np.where(band == 255, 0, band)
    assert g.ids[start_links(g, (1.0, 1.0, 0.0), free, RES, ORIGIN)[0]].tolist() == [0]
    # a robot touching the wall (0.15 m < its radius) links nowhere: its way out is the graph's
    assert not len(start_links(g, (2.35, 1.0, 0.0), occ, RES, ORIGIN)[0])


def test_raster_start_links_go_round_an_obstacle_and_step_out_of_its_margin():
    """A wall x 2.0-2.1, y 0-2 (inflated by 0.2 m: x 1.8-2.3, y up to 2.2). From (1.5, 1) node 0
    at (2.6, 1) is behind it: no straight link, but a path round the wall's rounded margin,
    about 2 x hypot(0.33, 0.98) + 0.6 = 2.7 m; node 1 at (4.5, 1), about 4.1 m round, is
    beyond a 3.5 m reach; the interactive node 2, in straight sight, is
    left to `start_links`. A start at
    (1.85, 0.51), 0.15 m from the wall, first steps to the nearest free cell centre
    (1.825, 0.525), 0.029 m away; with a 1 cm snap it links nowhere, nor from inside the wall."""
    occ = np.zeros((100, 100), np.uint8)
    occ[0:40, 40:42] = 1
    g = NavGraph.from_arrays([0, 1, 2], [[2.6, 1.0, 0], [4.5, 1.0, 0], [1.5, 2.0, 0]], [0] * 3,
                             [[0, 1]], kind=["free", "free", "interactive"], object_id=[-1, -1, 9])
    assert g.ids[start_links(g, (1.5, 1.0, 0.0), occ, RES, ORIGIN, reach=4.0)[0]].tolist() == [2]
    rows, lengths, legs, step = raster_start_links(g, (1.5, 1.0, 0.0), occ, RES, ORIGIN,
                                                   robot_radius=0.2, reach=3.5)
    assert g.ids[rows].tolist() == [0] and step == 0.0
    assert 2.6 <= lengths[0] <= 2.9
    assert g.ids[raster_start_links(g, (1.5, 1.0, 0.0), occ, RES, ORIGIN, reach=4.5)[0]].tolist() == [0, 1]
    leg = legs[0]
    assert leg[0] == pytest.approx([1.5, 1.0]) and leg[-1] == pytest.approx([2.6, 1.0])
    assert leg[:, 1].max() > 2.1 and lengths[0] == pytest.approx(
        np.linalg.norm(np.diff(leg, axis=0), axis=1).sum())
    assert path_is_free(leg, blocked_grid(occ, RES, ORIGIN, 0.2), RES, ORIGIN)
    rows, lengths, legs, step = raster_start_links(g, (1.85, 0.51, 0.0), occ, RES, ORIGIN,
                                                   robot_radius=0.2, reach=3.5)
    assert g.ids[rows].tolist() == [0] and step == pytest.approx(np.hypot(0.025, 0.015))
    assert legs[0][1] == pytest.approx([1.825, 0.525])
    assert path_is_free(legs[0][1:], blocked_grid(occ, RES, ORIGIN, 0.2), RES, ORIGIN)
    assert not len(raster_start_links(g, (1.85, 0.51, 0.0), occ, RES, ORIGIN, snap=0.01)[0])
    assert not len(raster_start_links(g, (2.05, 0.5, 0.0), occ, RES, ORIGIN)[0])


def test_raster_start_links_reach_an_obstacle_in_a_door_across_its_own_box_only():
    """A wall x 2.0-2.1 with a door y 2.0-2.8 that an obstacle (object 9, its box x 1.95-2.15)
    fills; its interactive node 2 at (2.05, 2.4), the free node 0 at (3, 2.4) behind it. A post
    x 1.6-1.8, y 2.9-3.1 stands on the straight line from the start (1.5, 3.5) to node 2, so
    no straight link. Round the post's left (its margin ends at x 1.4, y 2.7) and across the
    obstacle's box grown by 0.2 m (x 1.75-2.35, y 1.8-3.0) the leg is about
    hypot(0.1, 0.8) + hypot(0.65, 0.3) = 1.5 m; without the footprint there is none, and
    node 0 is not reached through the box: it is freed for the leg to its own node only."""
    occ = np.zeros((100, 100), np.uint8)
    occ[:, 40:42] = 1                                  # the wall and, in its door, the obstacle
    occ[58:62, 32:36] = 1                              # the post
    box = {9: np.array([[1.95, 2.0], [2.15, 2.8]])}
    g = NavGraph.from_arrays([0, 2], [[3.0, 2.4, 0], [2.05, 2.4, 0]], [0] * 2, [[0, 2]],
                             kind=["free", "interactive"], object_id=[-1, 9])
    start = (1.5, 3.5, 0.0)
    assert not len(start_links(g, start, occ, RES, ORIGIN, footprints=box)[0])
    assert not len(raster_start_links(g, start, occ, RES, ORIGIN)[0])
    rows, lengths, legs, step = raster_start_links(g, start, occ, RES, ORIGIN, footprints=box)
    assert g.ids[rows].tolist() == [2] and step == 0.0
    assert 1.4 <= lengths[0] <= 1.7
    leg = legs[0]
    assert leg[0] == pytest.approx([1.5, 3.5]) and leg[-1] == pytest.approx([2.05, 2.4])
    assert leg[:, 0].min() < 1.45                      # round the post's left
    blocked = blocked_grid(occ, RES, ORIGIN, 0.2)
    assert not path_is_free(leg, blocked, RES, ORIGIN)  # it crosses the obstacle's margin...
    grown = (np.arange(100)[None, :] * RES + RES / 2 >= 1.75) & (np.arange(100)[None, :] * RES + RES / 2 <= 2.35) \
        & (np.arange(100)[:, None] * RES + RES / 2 >= 1.8) & (np.arange(100)[:, None] * RES + RES / 2 <= 3.0)
    assert path_is_free(leg, blocked & ~grown, RES, ORIGIN)   # ...and nothing else
    # a reach shorter than the string-pulled leg drops it
    assert not len(raster_start_links(g, start, occ, RES, ORIGIN, footprints=box, reach=1.3)[0])


def test_goal_links_are_the_nodes_whose_straight_leg_gets_near_the_goal():
    """Same wall: the goal (3, 1) lies right of it. Node 0 (2.2, 1) is nearest but behind the
    wall: its leg stops at the wall inflated by the robot radius, 0.7 m off (linked for within =
    1, not for 0.5); node 1
    (3.5, 4.5), above the wall's end, walks straight down to the goal."""
    occ = np.zeros((100, 100), np.uint8)
    occ[0:80, 50:52] = 1
    g = NavGraph.from_arrays([0, 1], [[2.2, 1.0, 0], [3.5, 4.5, 0]], [0, 0], [[0, 1]])
    rows, legs, ends = goal_links(g, (3.0, 1.0, 0.0), occ, RES, ORIGIN, reach=4.0, within=0.5,
                                  robot_radius=0.2)
    assert g.ids[rows].tolist() == [1]
    assert ends[0] == pytest.approx([3.0, 1.0]) and legs[0] == pytest.approx(np.hypot(0.5, 3.5))
    rows, legs, ends = goal_links(g, (3.0, 1.0, 0.0), occ, RES, ORIGIN, reach=4.0, within=1.0)
    assert g.ids[rows].tolist() == [0, 1] and 0.05 < legs[0] < 0.15     # up to the inflated wall
    assert not len(goal_links(g, (3.0, 1.0, 0.0), occ, RES, ORIGIN, reach=3.0, within=0.5)[0])
