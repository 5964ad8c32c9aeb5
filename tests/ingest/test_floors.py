import numpy as np
import pytest

from ingest.config import FloorsConfig
from ingest.floors import assign_floors, detect_floors
from ingest.fusion import FusedCloud, fuse, from_point_cloud
from ingest.sources import open_source
from ingest.sources.base import PointCloud


def test_two_floor_house_gives_two_floors_at_their_heights(two_floor_cloud):
    cloud, house = two_floor_cloud
    floors = detect_floors(cloud)
    assert len(floors) == len(house.floors) == 2
    for found, true in zip(floors, house.floors):
        assert abs(found.z_floor - true.z) < 0.1
        assert abs(found.z_ceiling - true.ceiling) < 0.1
    # cameras ride 1.5 m above their floor
    which = assign_floors(cloud.camera_positions[:, 2], floors)
    assert set(which.tolist()) == {0, 1}


def test_the_papers_90_percent_rule_loses_the_upper_floor(two_floor_cloud):
    """Why peak_ratio defaults to 0.3: the upper floor's peak is about half the ground floor's."""
    cloud, _ = two_floor_cloud
    assert len(detect_floors(cloud, FloorsConfig(peak_ratio=0.9))) == 1


@pytest.mark.parametrize("tilt_deg", [0.0, 3.0, 6.0, 10.0])
def test_scannet_is_one_floor_even_tilted_and_noisy(scannet_cloud, tilt_deg):
    a = np.radians(tilt_deg)
    rot = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    noise = np.random.default_rng(0).normal(0, 0.02, scannet_cloud.xyz.shape)
    cloud = from_point_cloud(PointCloud(xyz=scannet_cloud.xyz @ rot.T + noise, rgb=scannet_cloud.rgb))
    floors = detect_floors(cloud)
    assert len(floors) == 1
    z = cloud.xyz[:, 2]
    # the floor starts in the lowest metre of the scan, never at a table top
    assert floors[0].z_floor < np.percentile(z, 1) + 0.5
    assert floors[0].z_ceiling - floors[0].z_floor > 2.0


def test_scannet_floor_and_ceiling_heights(scannet_cloud):
    floors = detect_floors(from_point_cloud(scannet_cloud))
    assert len(floors) == 1
    assert abs(floors[0].z_floor - 0.0) < 0.1 and 2.5 < floors[0].z_ceiling < 3.0


def test_seven_scenes_is_one_floor_below_the_cameras(shared_data):
    cloud = fuse(open_source(shared_data / "7scenes-redkitchen", stride=25).frames())
    floors = detect_floors(cloud)
    assert len(floors) == 1
    # a hand-held camera is carried 1.2-1.8 m above the floor
    height = np.median(cloud.camera_positions[:, 2]) - floors[0].z_floor
    assert 1.2 < height < 1.8


def test_maxima_exactly_slab_eps_apart_are_one_slab():
    """The grouping counts bins: maxima 0.50 m apart (eps) join, 0.51 m apart do not."""
    from ingest.floors import _slabs

    cfg = FloorsConfig()
    heights = np.arange(400) * cfg.bin_size + cfg.bin_size / 2
    for second, slabs in ((150, [(heights[100], heights[150]), (heights[300],) * 2]),
                          (151, [(heights[100],) * 2, (heights[151],) * 2, (heights[300],) * 2])):
        hist = np.zeros(400)
        hist[[100, second, 300]] = [10.0, 8.0, 9.0]
        assert _slabs(hist, heights, cfg) == slabs
