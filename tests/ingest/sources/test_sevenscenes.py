"""The 7-Scenes reader on the real redkitchen excerpt."""
from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest
from scipy.spatial import cKDTree

from ingest.sources import open_source
from ingest.sources.geometry import backproject


@pytest.fixture(scope="module")
def kitchen(seven):
    return open_source(seven)


@pytest.fixture(scope="module")
def first_frames(kitchen):
    frames = iter(kitchen.frames())
    return [next(frames) for _ in range(3)]


def test_loads_all_250_frames(kitchen):
    assert kitchen.format == "7scenes"
    assert len(kitchen) == 250 and len(kitchen.frames()) == 250
    frames = list(kitchen.frames())
    assert len(frames) == 250 and kitchen.skipped == []
    f = frames[0]
    assert f.color.shape == (480, 640, 3) and f.color.dtype == np.uint8
    assert f.depth.shape == (480, 640) and f.depth.dtype == np.float32
    np.testing.assert_allclose(f.intrinsics, [[585, 0, 320], [0, 585, 240], [0, 0, 1]])
    invalid = np.mean([(fr.depth == 0).mean() for fr in frames[::25]])
    assert 0.05 < invalid < 0.2                        # README: about 11 %
    assert np.nanmax(f.depth) < 10                     # 65535 is invalid, not 65.5 m
    path = np.linalg.norm(np.diff([fr.pose[:3, 3] for fr in frames], axis=0), axis=1).sum()
    assert 6 < path < 8                                # README: about 7 m
    assert kitchen.meta["depth_registered_to_color"] is False
    assert kitchen.meta["up"] == "gravity"


def test_frame0_backprojects_to_about_274k_points(first_frames):
    f = first_frames[0]
    points, ij = backproject(f.depth, f.intrinsics, f.pose)
    assert 265_000 < len(points) < 285_000
    assert f.color[ij[:, 0], ij[:, 1]].shape == (len(points), 3)


def test_stride_and_max_frames(seven):
    src = open_source(seven, stride=4, max_frames=10)
    assert len(src) == 10
    names = [f.name for f in src.frames()]
    assert names == [f"frame-{4 * 4 * i:06d}" for i in range(10)]


def test_overlapping_frames_agree_to_centimetres(first_frames):
    """Frames 0 and 8 (raw numbering) seen from their poses land on the same surfaces; with the
    poses read as world-to-camera instead they do not."""
    a, b = first_frames[0], first_frames[2]
    pa, _ = backproject(a.depth, a.intrinsics, a.pose, stride=2, max_depth=3.5)
    pb, _ = backproject(b.depth, b.intrinsics, b.pose, stride=2, max_depth=3.5)
    d, _ = cKDTree(pb).query(pa, distance_upper_bound=0.2)
    overlap = d[np.isfinite(d)]
    assert len(overlap) > 0.8 * len(pa)
    assert np.median(overlap) < 0.02 and np.percentile(overlap, 90) < 0.05
    wrong = np.linalg.inv(b.pose)
    pw, _ = backproject(b.depth, b.intrinsics, wrong, stride=2, max_depth=3.5)
    dw, _ = cKDTree(pw).query(pa, distance_upper_bound=0.2)
    assert np.isfinite(dw).mean() < 0.5


def test_world_is_z_up(kitchen, first_frames):
    """Surfaces of a kitchen are horizontal or vertical: after gravity alignment most normals are
    along z or perpendicular to it (a 20 degree tilt breaks that), and the camera is upright."""
    f = first_frames[0]
    points, _ = backproject(f.depth, f.intrinsics, f.pose, stride=2)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.05, max_nn=30))
    n = np.asarray(cloud.normals)

    def axis_aligned(normals):
        return np.mean((np.abs(normals[:, 2]) > 0.95) | (np.abs(normals[:, 2]) < 0.1))

    t = np.radians(20)
    tilt = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
    assert axis_aligned(n) > 0.45 and axis_aligned(n @ tilt.T) < 0.25
    assert f.pose[2, 1] < -0.8                          # camera y (down) points down the world z
    z = points[:, 2]
    floor = z < np.percentile(z, 5) + 0.05              # lowest points: the floor
    assert np.std(z[floor]) < 0.04 and f.pose[2, 3] - np.median(z[floor]) > 1.0
