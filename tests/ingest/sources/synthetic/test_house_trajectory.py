"""Scan trajectories: the paper's camera (1.5 m, level), step and turn sizes, every room visited,
poses rigid and in free space, stairs climbed."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ingest.sources.synthetic import free_space, generate_house, scan_trajectory


def _headings(poses):
    return np.arctan2(poses[:, 1, 2], poses[:, 0, 2])


@pytest.mark.parametrize("floors", [1, 2])
def test_trajectory_covers_every_room_in_small_steps(floors):
    house = generate_house(9, rooms=(4, 7), floors=floors, mode="blocking")
    poses = scan_trajectory(house)
    R = poses[:, :3, :3]
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-9)
    assert np.allclose(np.linalg.det(R), 1.0)
    assert np.allclose(poses[:, 2, 2], 0.0) and np.allclose(poses[:, :3, 1], [0, 0, -1])  # level
    steps = np.linalg.norm(np.diff(poses[:, :2, 3], axis=0), axis=1)
    assert steps.max() <= 0.2 + 1e-9
    turn = np.abs((np.diff(_headings(poses)) + np.pi) % (2 * np.pi) - np.pi)
    assert turn.max() <= math.radians(5) + 1e-9
    assert ((steps < 1e-9) | (turn < 1e-9)).all()          # either a step or a turn, never both
    floor_z = np.array([f.z for f in house.floors])
    for r in house.rooms:
        x0, y0, x1, y1 = r.bounds
        z = floor_z[r.floor] + 1.5
        inside = ((poses[:, 0, 3] > x0) & (poses[:, 0, 3] < x1) & (poses[:, 1, 3] > y0)
                  & (poses[:, 1, 3] < y1) & np.isclose(poses[:, 2, 3], z))
        assert inside.sum() >= 72, r.name                    # a full turn in every room
    on_floor = np.isclose(poses[:, 2, 3][:, None], floor_z[None] + 1.5).any(1)
    for st in house.stairs:                                  # the flight itself is not floor
        x0, y0, x1, y1 = st.footprint
        on_floor &= ~((poses[:, 0, 3] >= x0) & (poses[:, 0, 3] <= x1) & (poses[:, 1, 3] >= y0)
                      & (poses[:, 1, 3] <= y1))
    # every pose keeps >= 0.15 m from anything (paths run on the 0.2 m clearance raster but may
    # cut a cell corner)
    spaces = [free_space(house, f.level, "all", radius=0.15) for f in house.floors]
    for p in poses[on_floor]:
        level = int(np.argmin(np.abs(floor_z + 1.5 - p[2, 3])))
        assert spaces[level].is_free(p[0, 3], p[1, 3])
    if floors > 1:
        assert (~on_floor).sum() > 10                        # poses on the stairs, between floors


def test_stride_subsamples():
    house = generate_house(9, rooms=4)
    full = scan_trajectory(house)
    sub = scan_trajectory(house, stride=10)
    assert len(sub) == len(range(0, len(full), 10)) + (1 if (len(full) - 1) % 10 else 0)
    assert np.array_equal(sub[0], full[0]) and np.array_equal(sub[-1], full[-1])
