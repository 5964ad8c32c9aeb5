"""Every R2R_val_seen path is the weighted shortest path on its building's connectivity graph:
the planner must reproduce the viewpoint sequence and its length."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ingest.sources import open_source
from ingest.sources.mp3d import MP3DConnectivitySource
from planner import NavGraph, plan
from herodb.errors import FailedPrecondition, InvalidArgument

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "mp3d-connectivity"
pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason="shared MP3D data not present")


def _graph(scan: str) -> tuple[NavGraph, dict[str, int]]:
    data = open_source(DATA, format="mp3d-connectivity", scan=scan).nav_graph()
    g = NavGraph.from_arrays(np.arange(len(data.ids)), data.xyz, data.floor, data.edges)
    return g, {vp: i for i, vp in enumerate(data.ids)}


@pytest.fixture(scope="module")
def episodes() -> list[dict]:
    return json.loads((DATA / "R2R_val_seen.json").read_text())


def test_all_340_val_seen_paths(episodes):
    assert len(episodes) == 340
    graphs: dict[str, tuple[NavGraph, dict[str, int]]] = {}
    for ep in episodes:
        if ep["scan"] not in graphs:
            graphs[ep["scan"]] = _graph(ep["scan"])
        g, index = graphs[ep["scan"]]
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


def test_reader_forms_and_floors():
    one = DATA / "connectivity" / "17DRP5sb8fy_connectivity.json"
    a = open_source(one).nav_graph()
    b = open_source(DATA / "connectivity", scan="17DRP5sb8fy").nav_graph()
    assert a.ids == b.ids and len(a.ids) == 44      # 48 viewpoints, 44 included
    assert open_source(one).format == "mp3d-connectivity"
    assert set(a.floor.tolist()) == {0} and len(a.floor_heights) == 1
    # multi-floor: floors ordered by height, each floor's viewpoints near its level
    src = open_source(DATA, scan="1LXtFkjw3qL")
    m = src.nav_graph()
    assert len(m.floor_heights) >= 2 and np.all(np.diff(m.floor_heights) > 1.7)
    records = json.loads((DATA / "connectivity" / "1LXtFkjw3qL_connectivity.json").read_text())
    ground = np.array([r["pose"][11] - r["height"] for r in records if r["included"]])
    levels = np.asarray(m.floor_heights)
    assert np.array_equal(m.floor, np.argmin(np.abs(ground[:, None] - levels), axis=1))
    assert np.all(m.edges[:, 0] < m.edges[:, 1])
    with pytest.raises(FailedPrecondition):
        src.point_cloud()
    with pytest.raises(FailedPrecondition):
        next(iter(src.frames()))


def test_reader_errors(tmp_path):
    with pytest.raises(InvalidArgument, match="scan="):
        MP3DConnectivitySource(DATA / "connectivity")
    with pytest.raises(InvalidArgument, match="no scan"):
        MP3DConnectivitySource(DATA, scan="nope")
    bad = tmp_path / "x_connectivity.json"
    bad.write_text('[{"image_id": "a", "pose": [1]}]')
    with pytest.raises(InvalidArgument, match="row 0"):
        MP3DConnectivitySource(bad).nav_graph()
