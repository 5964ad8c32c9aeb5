"""Every R2R_val_seen path is the weighted shortest path on its building's connectivity graph:
the planner must reproduce the viewpoint sequence and its length."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ingest.sources import open_source
from planner import NavGraph, plan

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "mp3d-connectivity"
pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason="shared MP3D data not present")


class Buildings(dict):
    """scan -> (NavGraph, viewpoint id -> node id), each building read and built once."""

    def __missing__(self, scan: str) -> tuple[NavGraph, dict[str, int]]:
        data = open_source(DATA, format="mp3d-connectivity", scan=scan).nav_graph()
        g = NavGraph.from_arrays(np.arange(len(data.ids)), data.xyz, data.floor, data.edges)
        self[scan] = g, {vp: i for i, vp in enumerate(data.ids)}
        return self[scan]


@pytest.fixture(scope="module")
def buildings() -> Buildings:
    return Buildings()


def test_all_340_val_seen_paths(buildings):
    episodes = json.loads((DATA / "R2R_val_seen.json").read_text())
    assert len(episodes) == 340
    graphs = {}
    for ep in episodes:
        g, index = graphs[ep["scan"]] = buildings[ep["scan"]]
        want = [index[v] for v in ep["path"]]
        got = plan(g, want[0], want[-1])
        assert got.reachable, ep["path_id"]
        assert got.node_ids == want, ep["path_id"]
        recorded = sum(np.linalg.norm(g.xyz[a] - g.xyz[b]) for a, b in zip(want[:-1], want[1:]))
        assert got.length == pytest.approx(recorded, abs=0.01), ep["path_id"]
        if ep["path_id"] != 4554:   # README: its recorded distance disagrees with its own sequence
            assert got.length == pytest.approx(ep["distance"], abs=0.01), ep["path_id"]
        dij = plan(g, want[0], want[-1], heuristic=False)
        assert dij.node_ids == want
    assert len(graphs) == 56
    # the README's 7470 are the included viewpoints with an edge; 7 more are included but isolated
    assert sum(len(g) for g, _ in graphs.values()) == 7477
    assert sum(int((g.degree() > 0).sum()) for g, _ in graphs.values()) == 7470


def test_all_4675_train_paths(buildings):
    """R2R_train: 4675 paths over all 61 buildings, same viewpoints, same distance to 0.01 m."""
    episodes = json.loads((DATA / "R2R_train.json").read_text())
    assert len(episodes) == 4675 and len({ep["scan"] for ep in episodes}) == 61
    for ep in episodes:
        g, index = buildings[ep["scan"]]
        want = [index[v] for v in ep["path"]]
        got = plan(g, want[0], want[-1])
        assert got.node_ids == want, ep["path_id"]
        assert got.length == pytest.approx(ep["distance"], abs=0.01), ep["path_id"]


def test_points_snap_to_viewpoints_and_floors(buildings):
    """A query by (x, y, z) point: the floor is picked by height, the viewpoint by distance."""
    g, index = buildings["1LXtFkjw3qL"]
    top = int(g.floor.max())
    on_top = np.flatnonzero(g.floor == top)
    a, b = g.xyz[on_top[0]], g.xyz[on_top[-1]]
    got = plan(g, a + [0.1, 0.0, 0.0], b + [0.0, -0.2, 0.0])
    assert got.node_ids[0] == on_top[0] and got.node_ids[-1] == on_top[-1]
    assert got.start_snap == pytest.approx(0.1) and got.goal_snap == pytest.approx(0.2)
    assert got.length == pytest.approx(plan(g, int(on_top[0]), int(on_top[-1])).length)
