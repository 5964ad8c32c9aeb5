from __future__ import annotations

import numpy as np
import pytest

from planner_floors import RES, room_with_island, two_rooms
from planner import PlannerInputError, voronoi_graph
from planner.render import render
from planner.voronoi import clearance_map, skeleton


def cycle_rank(g) -> int:
    return g.n_edges - len(g) + len(g.components())


def test_door_joins_two_rooms(png_dir):
    m = two_rooms(door=0.8)
    g = voronoi_graph(m, RES, (0.0, 0.0))
    assert len(g.components()) == 1
    # the graph crosses the wall (x 4.2-4.4) only through the door (y 1.8-2.6)
    s, d = g.edge_index()
    a, b = g.xyz[s], g.xyz[d]
    crossing = (np.minimum(a[:, 0], b[:, 0]) < 4.3) & (np.maximum(a[:, 0], b[:, 0]) > 4.3)
    assert crossing.sum() == 1
    y = (a[crossing, 1] + b[crossing, 1]) / 2
    assert 1.8 < y[0] < 2.6
    # every waypoint is in free space and keeps at least the default 0.2 m clearance
    rc = np.floor(g.xyz[:, [1, 0]] / RES).astype(int)
    assert m[rc[:, 0], rc[:, 1]].all() and (g.clearance >= 0.2 - 1e-9).all()
    fig = render(m, RES, (0.0, 0.0), skeleton=skeleton(m), graph=g, title="two rooms, 0.8 m door")
    fig.savefig(png_dir / "two_rooms.png")


def test_closed_door_gives_two_components():
    g = voronoi_graph(two_rooms(blocked_door=True), RES, (0.0, 0.0))
    comps = g.components()
    assert len(comps) == 2 and abs(len(comps[0]) - len(comps[1])) <= 2
    xs = [np.sort(g.xyz[g.index_of(c), 0])[[0, -1]] for c in comps]
    assert sorted(x[1] < 4.3 for x in xs) == [False, True]     # one left of the wall, one right


def test_loop_around_an_island_stays_a_loop(png_dir):
    m = room_with_island()
    g = voronoi_graph(m, RES, (0.0, 0.0))
    assert len(g.components()) == 1 and cycle_rank(g) == 1
    # the loop's waypoints keep clear of the pillar (x, y 2.0-3.0)
    inside = (np.abs(g.xyz[:, 0] - 2.5) < 0.5) & (np.abs(g.xyz[:, 1] - 2.5) < 0.5)
    assert not inside.any()
    render(m, RES, (0.0, 0.0), skeleton=skeleton(m), graph=g, title="island").savefig(png_dir / "island.png")


def test_spacing_and_raster_convention():
    # a 0.6 m wide, 6 m long corridor: one straight line of waypoints about 0.5 m apart
    m = np.zeros((20, 130), bool)
    m[4:16, 5:125] = True
    g = voronoi_graph(m, RES, (10.0, -3.0), z=1.25, floor=2, id_start=500)
    assert g.ids.min() == 500 and set(g.floor.tolist()) == {2} and np.all(g.xyz[:, 2] == 1.25)
    assert len(g.components()) == 1 and cycle_rank(g) == 0
    # centre line: rows 4..15 have their middle at y = -3 + (9.5 + 0.5) * RES; the two ends bend
    # a little towards a corner (what is left of the pruned corner ridges)
    # (an even width puts the ridge on one of the two middle rows: half a cell off)
    assert np.median(g.xyz[:, 1]) == pytest.approx(-3.0 + 10 * RES, abs=RES / 2 + 1e-9)
    assert np.all(np.abs(g.xyz[:, 1] - (-2.5)) <= 0.15)
    steps = g.edge_length
    assert 0.4 <= np.median(steps) <= 0.6
    xmin = g.xyz[:, 0].min()
    assert 10.0 + 5 * RES < xmin < 10.0 + 5 * RES + 0.6


def test_spurs_and_fragments_are_removed():
    m = two_rooms()
    m[70:76, 20:22] = False                 # small pillar: would add a short side ridge
    m = m.copy()
    blob = np.zeros_like(m)
    blob[0:3, 0:3] = True                   # tiny free fragment in the corner, outside the wall
    g = voronoi_graph(m | blob, RES, (0.0, 0.0))
    assert len(g.components()) == 1
    deg = g.degree()
    leaves = np.flatnonzero(deg == 1)
    # every dead end lies at least min_spur away (along the graph) from its junction
    for leaf in leaves:
        path, cur, prev, length = [leaf], leaf, -1, 0.0
        s, d = g.edge_index()
        while deg[cur] <= 2:
            nxt = [v for v in np.concatenate([d[s == cur], s[d == cur]]) if v != prev]
            if not nxt:
                break
            length += np.linalg.norm(g.xyz[cur] - g.xyz[nxt[0]])
            prev, cur = cur, nxt[0]
        assert length >= 0.6 - 1e-6


def test_clearance_map_counts_the_border_as_blocked():
    m = np.ones((5, 5), bool)
    c = clearance_map(m, 0.1)
    assert c[2, 2] == pytest.approx(0.3) and c[0, 0] == pytest.approx(0.1)


def test_bad_mask_arguments():
    with pytest.raises(PlannerInputError, match="navigable"):
        voronoi_graph(np.zeros(5, bool), RES, (0, 0))
    with pytest.raises(PlannerInputError, match="resolution"):
        voronoi_graph(np.zeros((5, 5), bool), 0.0, (0, 0))
    assert len(voronoi_graph(np.zeros((5, 5), bool), RES, (0, 0))) == 0
