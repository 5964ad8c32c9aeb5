"""Small hand-made floors for the planner tests (raster convention of planner.voronoi).
Imported by name (tests/planner is on sys.path under pytest's rootdir import mode)."""
from __future__ import annotations

import numpy as np

RES = 0.05


def two_rooms(door: float = 0.8, blocked_door: bool = False) -> np.ndarray:
    """Two 4 x 4 m rooms side by side, a 0.1 m wall between them with a `door` m wide gap
    centred at y = 2.2 m; free = True. Room A spans x 0.2-4.2, room B x 4.4-8.4."""
    m = np.zeros((88, 172), bool)
    m[4:84, 4:84] = True
    m[4:84, 88:168] = True
    half = int(round(door / RES / 2))
    if not blocked_door:
        m[44 - half:44 + half, 84:88] = True
    return m


def room_with_island() -> np.ndarray:
    """A 4.5 x 4.5 m room with a 1 x 1 m pillar in the middle."""
    m = np.zeros((100, 100), bool)
    m[5:95, 5:95] = True
    m[40:60, 40:60] = False
    return m
