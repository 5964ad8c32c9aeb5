"""The Matterport3D connectivity reader (format mp3d-connectivity) on the real data."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from herodb.errors import FailedPrecondition, InvalidArgument
from ingest.sources import open_source
from ingest.sources.mp3d import MP3DConnectivitySource

DATA = Path(__file__).resolve().parents[3] / ".." / "shared" / "data" / "mp3d-connectivity"
pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason="shared MP3D data not present")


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
