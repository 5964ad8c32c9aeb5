"""Ray-cast rendering: depth against hand-computed geometry, labels and instances against the
ground-truth objects, determinism, sensor noise."""
from __future__ import annotations

import math

import numpy as np
import pytest

from ingest.sources.synthetic import generate_house
from ingest.sources.synthetic.categories import CATEGORY_ID
from ingest.sources.synthetic.model import Floor, Furniture, House, Room, Surface
from ingest.sources.synthetic.render import DepthNoise, Renderer, intrinsics
from ingest.sources.synthetic.trajectory import camera_pose, scan_trajectory


def _backproject(depth, K, pose):
    v, u = np.nonzero(depth > 0)
    d = depth[v, u]
    cam = np.stack([(u - K[0, 2]) * d / K[0, 0], (v - K[1, 2]) * d / K[1, 1], d, np.ones_like(d)])
    return (pose @ cam)[:3].T, v, u


@pytest.fixture
def wall_box_house():
    """A floor, a wall whose face is the plane x = 3, and a 0.5 m carton in front of it."""
    carton = Furniture(1, "carton", 0, 0, (2.0, 1.75, 0.0), (2.5, 2.25, 0.5), (0.7, 0.5, 0.3))
    return House(0, {}, (0.0, 0.0, 3.0, 4.0), 0.1, (0.9, 0.9, 0.9), [Floor(0, 0.0, 2.7)],
                 [Room(0, 0, "living room", "living room", (0.0, 0.0, 3.0, 4.0), (0.0, 0.0, 3.0, 4.0))],
                 structure=[Surface("wall", 0, (3.0, -5.0, -1.0), (3.1, 9.0, 4.0)),
                            Surface("floor", 0, (-5.0, -5.0, -0.1), (3.0, 9.0, 0.0))],
                 objects=[carton])


def test_intrinsics_have_the_requested_field_of_view():
    K = intrinsics(640, 480, 90.0)
    assert K[0, 0] == pytest.approx(320.0) and K[1, 1] == K[0, 0]
    assert 2 * math.degrees(math.atan((640 / 2) / K[0, 0])) == pytest.approx(90.0)


def test_depth_of_a_wall_at_known_distance(wall_box_house):
    r = Renderer(wall_box_house, 64, 48)
    pose = camera_pose(0.0, 2.0, 1.5, 0.0)            # 3 m in front of the wall, facing +x
    img = r.render(pose)
    wall = img.labels == CATEGORY_ID["wall"]
    assert wall[:20].all()                            # the upper rows see only the wall
    assert np.allclose(img.depth[wall], 3.0, atol=1e-4)  # planar depth, not range
    # a floor pixel: the ray through row v drops 1.5 m at depth 1.5 f / (v - cy) = 2.341 m
    K = r.K
    v = 44
    assert img.labels[v, 5] == CATEGORY_ID["floor"]
    assert img.depth[v, 5] == pytest.approx(1.5 * 32 / (44 - 23.5), abs=1e-4)
    pts, _, _ = _backproject(np.where(wall, img.depth, 0), K, pose)
    assert np.allclose(pts[:, 0], 3.0, atol=1e-4)
    assert img.instances[wall].max() == 0             # structure has no instance id


def test_instances_cover_their_objects(wall_box_house):
    r = Renderer(wall_box_house, 160, 120)
    pose = camera_pose(0.0, 2.0, 1.5, 0.0)
    img = r.render(pose)
    mask = img.instances == 1
    assert mask.sum() > 50
    assert (img.labels[mask] == CATEGORY_ID["carton"]).all()
    pts, _, _ = _backproject(np.where(mask, img.depth, 0), r.K, pose)
    assert (pts >= np.array([2.0, 1.75, 0.0]) - 1e-3).all() and (pts <= np.array([2.5, 2.25, 0.5]) + 1e-3).all()
    # seen from 1.5 m up and 2 m away, the carton's near face is at x = 2.0 and its top at z = 0.5
    assert np.isclose(pts[:, 0], 2.0, atol=1e-3).any() and np.isclose(pts[:, 2], 0.5, atol=1e-3).any()


def test_generated_house_frames_agree_with_ground_truth():
    house = generate_house(3, rooms=6, mode="mixed")
    poses = scan_trajectory(house, stride=40)
    r = Renderer(house, 80, 60)
    by_id = {o.instance_id: o for o in house.objects}
    seen = set()
    for pose in poses:
        img = r.render(pose)
        assert (img.depth > 0).mean() > 0.99             # closed house: every ray hits something
        pts, v, u = _backproject(img.depth, r.K, pose)
        inst = img.instances[v, u]
        for i in np.unique(inst[inst > 0]):
            o = by_id[int(i)]
            assert (img.labels[v, u][inst == i] == o.category_id).all()
            p = pts[inst == i]
            assert (p >= np.array(o.bbox_min) - 2e-3).all() and (p <= np.array(o.bbox_max) + 2e-3).all()
            seen.add(int(i))
        assert pts[:, 2].min() >= house.floors[0].z - 1e-3 and pts[:, 2].max() <= house.floors[0].ceiling + 1e-3
    assert len(seen) >= len(house.objects) // 3


def test_rendering_is_deterministic_bytes():
    house = generate_house(5, rooms=4)
    pose = scan_trajectory(house)[7]
    a = Renderer(house, 64, 48, noise=DepthNoise()).render(pose, noise_seed=(5, 7))
    b = Renderer(generate_house(5, rooms=4), 64, 48, noise=DepthNoise()).render(pose, noise_seed=(5, 7))
    for x, y in ((a.color, b.color), (a.depth, b.depth), (a.labels, b.labels), (a.instances, b.instances)):
        assert x.tobytes() == y.tobytes()


def test_depth_noise_is_seeded_with_holes():
    house = generate_house(5, rooms=4)
    pose = scan_trajectory(house)[0]
    clean = Renderer(house, 160, 120).render(pose)
    noisy = Renderer(house, 160, 120, noise=DepthNoise(hole_fraction=0.05, hole_size=4))
    a, b = noisy.render(pose, noise_seed=1), noisy.render(pose, noise_seed=2)
    assert not np.array_equal(a.depth, b.depth)
    holes = (a.depth == 0) & (clean.depth > 0)
    assert 0.02 < holes.mean() < 0.1
    ok = a.depth > 0
    err = np.abs(a.depth[ok] - clean.depth[ok])
    assert 0 < err.mean() < 0.05
    assert np.array_equal(a.color, clean.color)       # noise touches depth only
