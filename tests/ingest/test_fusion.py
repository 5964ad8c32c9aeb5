import numpy as np
import pytest

from herodb.errors import InvalidArgument
from ingest.config import FusionConfig
from ingest.fusion import fuse, from_point_cloud
from ingest.sources import open_source
from ingest.sources.base import PointCloud


def test_views_record_the_points_they_see(two_floor_cloud):
    cloud, _ = two_floor_cloud
    assert 0 < len(cloud.views) <= FusionConfig().max_views
    for view in cloud.views[::7]:
        pose = view.pose
        cam = (cloud.xyz[view.point_idx] - pose[:3, 3]) @ pose[:3, :3]
        u = np.round(cam[:, 0] / cam[:, 2] * view.intrinsics[0, 0] + view.intrinsics[0, 2])
        v = np.round(cam[:, 1] / cam[:, 2] * view.intrinsics[1, 1] + view.intrinsics[1, 2])
        assert np.array_equal((v * view.width + u).astype(np.int64), view.pixel)
        depth = view.depth.ravel()[view.pixel]
        assert np.all(np.abs(cam[:, 2] - depth) < np.maximum(0.05, 0.02 * depth))
        assert len(view.point_idx) > 1000


def test_one_point_per_voxel_and_labels_voted_per_voxel(two_floor_cloud):
    cloud, house = two_floor_cloud
    keys = np.floor(cloud.xyz / 0.05).astype(np.int64)
    assert len(np.unique(keys, axis=0)) == len(cloud)
    names = {v: k for k, v in cloud.label_names.items()} if cloud.label_names else None
    floor_id = 2 if names is None else names["floor"]     # synthetic category ids
    z = cloud.xyz[cloud.semantic == floor_id, 2]
    heights = np.array([f.z for f in house.floors])
    off = np.abs(z[:, None] - heights[None]).min(axis=1)
    # the floor surfaces, and at the stair opening the slab's 0.2 m thick edge face
    assert np.percentile(off, 99) < 0.02 and off.max() < 0.2
    assert len(np.unique(cloud.instance)) > 10
    assert cloud.normals.shape == cloud.xyz.shape
    assert np.allclose(np.linalg.norm(cloud.normals, axis=1), 1, atol=1e-6)


def test_seven_scenes_views_are_thinned_evenly(shared_data):
    src = open_source(shared_data / "7scenes-redkitchen", stride=25)     # 10 frames
    cloud = fuse(src.frames(), FusionConfig(max_views=4))
    assert len(cloud.camera_positions) == 10
    # kept 0..100 (5 > 4: thinned to 0, 50, 100), then every 2nd: 150, 200 (5 again: thinned)
    assert [v.index for v in cloud.views] == [0, 100, 200]
    assert cloud.semantic is None and cloud.instance is None


def test_bad_inputs():
    with pytest.raises(InvalidArgument, match="no frames"):
        fuse(iter([]))
    xyz = np.zeros((4, 3))
    xyz[2, 1] = np.nan
    with pytest.raises(InvalidArgument, match="row 2"):
        from_point_cloud(PointCloud(xyz=xyz, rgb=np.zeros((4, 3), np.uint8)))
    with pytest.raises(InvalidArgument, match="N x 3"):
        from_point_cloud(PointCloud(xyz=np.zeros((0, 3)), rgb=np.zeros((0, 3), np.uint8)))



@pytest.fixture(scope="module")
def tsdf_two_floors():
    src = open_source("synthetic:seed=2,rooms=5,floors=2,stride=12,width=320,height=240")
    return fuse(src.frames(), FusionConfig(method="tsdf", voxel_size=0.05)), src.ground_truth()


def test_tsdf_fusion_one_surface_point_per_voxel_with_voted_labels(tsdf_two_floors):
    cloud, house = tsdf_two_floors
    keys = np.floor(cloud.xyz / 0.05).astype(np.int64)
    assert len(np.unique(keys, axis=0)) == len(cloud)
    names = {v: k for k, v in cloud.label_names.items()} if cloud.label_names else None
    floor_id = 2 if names is None else names["floor"]
    z = cloud.xyz[cloud.semantic == floor_id, 2]
    off = np.abs(z[:, None] - np.array([f.z for f in house.floors])[None]).min(axis=1)
    # the TSDF rounds the floor-wall corners off (by less than its truncation): 1-2% of points
    assert np.median(off) < 0.01 and np.percentile(off, 98) < 0.02 and off.max() < 0.2
    assert len(np.unique(cloud.instance)) > 10
    assert np.allclose(np.linalg.norm(cloud.normals, axis=1), 1, atol=1e-6)
    for view in cloud.views[::9]:
        assert view.point_idx.max() < len(cloud) and len(view.point_idx) > 1000
        cam = (cloud.xyz[view.point_idx] - view.pose[:3, 3]) @ view.pose[:3, :3]
        depth = view.depth.ravel()[view.pixel]
        assert np.all(np.abs(cam[:, 2] - depth) < np.maximum(0.05, 0.02 * depth))


def test_unknown_fusion_method_is_refused():
    with pytest.raises(InvalidArgument, match="fusion method 'marching'"):
        fuse(iter([]), FusionConfig(method="marching"))


@pytest.mark.parametrize("spec", ["7scenes", "synthetic:seed=1,rooms=3,mode=mixed,width=160,height=120,stride=8"])
def test_points_fusion_on_threads_is_the_one_thread_fusion(spec, shared_data, monkeypatch):
    """Frames' parts and the views are computed side by side; the cloud and every view are the
    same, bit for bit, as when one thread computes them in order."""
    from ingest import fusion

    src = open_source(shared_data / "7scenes-redkitchen", stride=25) if spec == "7scenes" \
        else open_source(spec)
    frames = list(src.frames())
    two = fuse(iter(frames), FusionConfig())
    monkeypatch.setattr(fusion, "_THREADS", 1)
    one = fuse(iter(frames), FusionConfig())
    for name in ("xyz", "rgb", "normals", "semantic", "instance", "camera_positions"):
        a, b = getattr(one, name), getattr(two, name)
        assert (a is None and b is None) or np.array_equal(a, b), name
    assert len(one.views) == len(two.views) > 1
    for a, b in zip(one.views, two.views):
        assert a.index == b.index
        assert np.array_equal(a.point_idx, b.point_idx) and np.array_equal(a.pixel, b.pixel)


@pytest.mark.parametrize("value, threads", [(None, 2), ("1", 1), ("2", 2), ("16", 2), ("", 2),
                                            ("four", 2)])
def test_fusion_threads_follow_the_process_cpu_share(value, threads, monkeypatch):
    """A Ray task's OMP_NUM_THREADS (its CPUs) caps the fusion's threads; unset or unreadable,
    the fusion uses its two."""
    from ingest.fusion import fusion_threads

    if value is None:
        monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    else:
        monkeypatch.setenv("OMP_NUM_THREADS", value)
    assert fusion_threads() == threads
