import numpy as np
import pytest

from planner.poses import path_poses, path_yaws


def test_each_waypoint_faces_the_next_and_pauses_keep_the_heading():
    pts = [[0, 0, 0], [0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 0.5], [0, 1, 0]]
    yaw = np.degrees(path_yaws(np.array(pts, float)))
    # a stationary start takes the first heading; going up in place keeps it
    assert yaw.tolist() == pytest.approx([0, 0, 90, 90, 180, 180])
    poses = path_poses(np.array(pts, float))
    assert poses.shape == (6, 7) and np.allclose(poses[:, :3], pts)
    assert np.allclose(poses[2, 3:], [0, 0, np.sqrt(0.5), np.sqrt(0.5)])
    assert np.allclose(poses[5, 3:], [0, 0, 1, 0])


def test_degenerate_paths():
    assert path_poses(np.zeros((0, 3))).shape == (0, 7)
    assert path_poses(np.zeros((1, 3)))[0].tolist() == [0, 0, 0, 0, 0, 0, 1]
