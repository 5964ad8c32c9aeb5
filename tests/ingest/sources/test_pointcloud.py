"""Plain point clouds: an N x 6 .npy and a PLY written by Open3D, from the real ScanNet cloud."""
from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from herodb.errors import InvalidArgument
from ingest.sources import open_source


@pytest.fixture(scope="module")
def vert(shared_data):
    return np.load(shared_data / "scannet-scene0000_00" / "scene0000_00_vert_all.npy")[::20]


def test_npy_cloud(vert, tmp_path):
    np.save(tmp_path / "room.npy", vert)
    src = open_source(tmp_path / "room.npy")
    assert src.format == "pointcloud" and len(src) == 0
    cloud = src.point_cloud()
    np.testing.assert_allclose(cloud.xyz, vert[:, :3], atol=1e-6)
    np.testing.assert_array_equal(cloud.rgb, vert[:, 3:].astype(np.uint8))
    assert cloud.semantic is None
    with pytest.raises(Exception, match="no frames"):
        src.frames()


def test_open3d_ply_and_up_axis(vert, tmp_path):
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(vert[:, :3].astype(np.float64)))
    pc.colors = o3d.utility.Vector3dVector(vert[:, 3:] / 255.0)
    o3d.io.write_point_cloud(str(tmp_path / "room.ply"), pc)
    cloud = open_source(tmp_path / "room.ply").point_cloud()
    np.testing.assert_allclose(cloud.xyz, vert[:, :3], atol=1e-6)
    np.testing.assert_array_equal(cloud.rgb, vert[:, 3:].astype(np.uint8))
    y_up = open_source(tmp_path / "room.ply", up="y").point_cloud()
    np.testing.assert_allclose(y_up.xyz[:, 2], vert[:, 1], atol=1e-6)   # old y is the new z


def test_bad_clouds(vert, tmp_path):
    np.save(tmp_path / "five.npy", vert[:, :5])
    with pytest.raises(InvalidArgument, match="N x 6") as e:
        open_source(tmp_path / "five.npy")
    assert e.value.field == "shape"
    bad = vert.copy()
    bad[7, 1] = np.nan
    np.save(tmp_path / "nan.npy", bad)
    with pytest.raises(InvalidArgument, match="NaN") as e:
        open_source(tmp_path / "nan.npy")
    assert e.value.row == 7 and e.value.field == "xyz"
    (tmp_path / "junk.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 9\n"
                                        b"property float x\nend_header\n\x00\x00")
    with pytest.raises(InvalidArgument):
        open_source(tmp_path / "junk.ply")
