"""Back-projection, pose/intrinsics checks and convention conversions, on hand-checked cases."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from herodb.errors import InvalidArgument
from ingest.sources.geometry import (backproject, check_intrinsics, check_pose, normalise_pose,
                                     opengl_to_opencv, up_to_z, w2c_to_c2w, y_up_to_z_up)

K = np.array([[100.0, 0, 2.0], [0, 100.0, 1.0], [0, 0, 1]])


def _pose(angles=(10, 20, 30), t=(1.0, -2.0, 0.5)):
    p = np.eye(4)
    p[:3, :3] = Rotation.from_euler("xyz", angles, degrees=True).as_matrix()
    p[:3, 3] = t
    return p


def test_backproject_hand_checked():
    depth = np.array([[2.0, 0.0, 1.0, 1.0], [np.nan, 1.0, 4.0, 1.0], [1.0, 1.0, 1.0, 1.0]],
                     np.float32)
    points, ij = backproject(depth, K, np.eye(4))
    assert len(points) == 10                               # one 0 and one NaN dropped
    np.testing.assert_allclose(points[0], [(0 - 2) * 2 / 100, (0 - 1) * 2 / 100, 2])
    np.testing.assert_array_equal(ij[0], [0, 0])
    shifted, _ = backproject(depth, K, _pose())
    np.testing.assert_allclose(shifted, points @ _pose()[:3, :3].T + _pose()[:3, 3])
    near, ij = backproject(depth, K, np.eye(4), max_depth=1.5, stride=2)
    assert ij.tolist() == [[0, 2], [2, 0], [2, 2]] and (near[:, 2] == 1).all()


def test_check_pose_accepts_and_reorthonormalises():
    p = _pose()
    p[:3, :3] *= 1 + 1e-4
    q = check_pose(p, "x.txt")
    np.testing.assert_allclose(q[:3, :3].T @ q[:3, :3], np.eye(3), atol=1e-12)


@pytest.mark.parametrize("change, words", [
    (lambda p: p.__setitem__((1, 1), np.nan), "NaN"),
    (lambda p: p.__setitem__((3, 0), 1.0), "last row"),
    (lambda p: p[:3, :3].__imul__(2.0), "not rigid"),
    (lambda p: p[:3, 0].__imul__(-1.0), "not rigid"),          # a reflection, det -1
])
def test_check_pose_rejects(change, words):
    p = _pose()
    change(p)
    with pytest.raises(InvalidArgument, match=words) as e:
        check_pose(p, "x.txt")
    assert e.value.path == "x.txt" and e.value.field == "pose"
    with pytest.raises(InvalidArgument, match="4 x 4"):
        check_pose(np.eye(3), "x.txt")


def test_check_intrinsics():
    good = np.array([[525.0, 0, 319.5], [0, 525, 239.5], [0, 0, 1]])
    np.testing.assert_array_equal(check_intrinsics(good, 640, 480, "k"), good)
    for bad in (good * np.nan, good[:2], np.diag([0.0, 525, 1])):
        with pytest.raises(InvalidArgument) as e:
            check_intrinsics(bad, 640, 480, "k")
        assert e.value.field == "intrinsics"
    with pytest.raises(InvalidArgument, match="outside"):
        check_intrinsics(good, 160, 120, "k")                   # principal point of a 640 image


def test_conversions():
    c2w = _pose()
    np.testing.assert_allclose(w2c_to_c2w(np.linalg.inv(c2w)), c2w, atol=1e-12)
    # an OpenGL camera looks down its -z: the OpenCV forward axis is the negated GL z
    gl = opengl_to_opencv(c2w)
    np.testing.assert_allclose(gl[:3, 2], -c2w[:3, 2])
    np.testing.assert_allclose(gl[:3, 1], -c2w[:3, 1])
    np.testing.assert_allclose(y_up_to_z_up(np.eye(4))[:3, :3] @ [0, 1, 0], [0, 0, 1])
    for axis, v in [("y", [0, 1, 0]), ("-y", [0, -1, 0]), ("x", [1, 0, 0]), ("z", [0, 0, 1]),
                    ("-z", [0, 0, -1]), ([0.1, 0.9, 0.4], [0.1, 0.9, 0.4])]:
        r = up_to_z(axis)[:3, :3]
        np.testing.assert_allclose(r @ (np.array(v) / np.linalg.norm(v)), [0, 0, 1], atol=1e-12)
        assert np.isclose(np.linalg.det(r), 1)
    np.testing.assert_allclose(up_to_z("y"), y_up_to_z_up(np.eye(4)), atol=1e-12)
    world = up_to_z("y")
    stored = np.linalg.inv(opengl_to_opencv(c2w))               # w2c of an OpenGL camera
    np.testing.assert_allclose(normalise_pose(stored, direction="w2c", axes="opengl", world=world),
                               world @ c2w, atol=1e-12)
    with pytest.raises(InvalidArgument):
        normalise_pose(c2w, direction="c2c")
    with pytest.raises(InvalidArgument):
        up_to_z("w")
