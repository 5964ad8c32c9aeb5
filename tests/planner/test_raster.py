from __future__ import annotations

import numpy as np

from planner.raster import cells, segment_points


def crossed(a, b, res=0.1, origin=(0.0, 0.0)):
    r, c, _ = cells(segment_points(np.array(a), np.array(b), res, origin), res, origin, (100, 100))
    return sorted(set(zip(r.tolist(), c.tolist())))


def test_segment_cells_by_hand():
    # x crosses 0.1 (t~0.32) and 0.2 (t~0.68); y crosses 0.1 at t=0.9 (x=0.262): cells
    # (0,0) -> (0,1) -> (0,2) -> (1,2)
    assert crossed((0.01, 0.01), (0.29, 0.11)) == [(0, 0), (0, 1), (0, 2), (1, 2)]
    # a segment that only clips a corner region still lists the clipped cell
    assert (1, 0) in crossed((0.0999, 0.05), (0.05, 0.1001))
    assert crossed((0.05, 0.05), (0.05, 0.05)) == [(0, 0)]
    # world <-> cell convention with an origin
    r, c, inside = cells(np.array([[10.05, -2.95], [9.0, 0.0]]), 0.1, (10.0, -3.0), (5, 5))
    assert (r[0], c[0]) == (0, 0) and inside.tolist() == [True, False]
