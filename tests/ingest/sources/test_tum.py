"""TUM RGB-D sequences (synthetic, written to tmp) and single TUM/NYU/SUN frames (real)."""
from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation

from herodb.errors import InvalidArgument
from ingest.sources import open_source
from ingest.sources.tum import associate, quaternion_pose

T0 = 1305031102.0


def _gt_pose(t: float) -> np.ndarray:
    p = np.eye(4)
    p[:3, :3] = Rotation.from_euler("z", 10 * (t - T0), degrees=True).as_matrix()
    p[:3, 3] = [t - T0, 0.5, 1.5]
    return p


def write_sequence(root, rgb_t, depth_t, gt_t, depth_m=1.5):
    """A TUM folder: 8 x 6 images, depth `depth_m` metres, ground truth `_gt_pose`."""
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    rng = np.random.default_rng(0)
    lines = ["# color images", "# timestamp filename"]
    for t in rgb_t:
        Image.fromarray(rng.integers(0, 255, (6, 8, 3), np.uint8)).save(root / f"rgb/{t:.6f}.png")
        lines.append(f"{t:.6f} rgb/{t:.6f}.png")
    (root / "rgb.txt").write_text("\n".join(lines) + "\n")
    lines = ["# depth maps"]
    for t in depth_t:
        depth = np.full((6, 8), depth_m * 5000, np.uint16)
        Image.fromarray(depth).save(root / f"depth/{t:.6f}.png")
        lines.append(f"{t:.6f} depth/{t:.6f}.png")
    (root / "depth.txt").write_text("\n".join(lines) + "\n")
    lines = ["# ground truth trajectory", "# timestamp tx ty tz qx qy qz qw"]
    for t in gt_t:
        p = _gt_pose(t)
        q = Rotation.from_matrix(p[:3, :3]).as_quat()
        lines.append(f"{t:.4f} " + " ".join(f"{v:.6f}" for v in (*p[:3, 3], *q)))
    (root / "groundtruth.txt").write_text("\n".join(lines) + "\n")
    return root


def small_k():
    return [[8.0, 0, 4.0], [0, 8.0, 3.0], [0, 0, 1]]


def test_association_pairs_nearest_unique_within_max_difference():
    a = np.array([0.0, 0.010, 0.100, 0.200])
    b = np.array([0.004, 0.107, 0.5])
    assert associate(a, b, 0.02) == [(0, 0), (2, 1)]          # 0.010 loses 0.004 to 0.0
    assert associate(a, b, 0.005) == [(0, 0)]


def test_sequence_association_and_poses(tmp_path):
    rgb = T0 + np.arange(6) / 30
    depth = np.delete(rgb, 3) + 0.006                          # frame 3 has no depth
    depth = np.append(depth, T0 + 5.0)                         # a depth with no colour
    gt = T0 + 0.1 + np.arange(0, 0.2, 0.01)                     # starts after frame 2
    root = write_sequence(tmp_path / "seq", rgb, depth, gt)
    src = open_source(root, intrinsics=small_k())
    # frame 3 lacks depth; frames 0-2 are more than 0.02 s before the first pose
    assert src.format == "tum" and len(src) == 2
    frames = list(src.frames())
    assert [f.timestamp for f in frames] == pytest.approx([rgb[4], rgb[5]], abs=1e-6)
    assert [f.name for f in frames] == [f"{rgb[4]:.6f}", f"{rgb[5]:.6f}"]
    assert src.meta["unmatched"] == {"rgb_without_depth": 1, "rgb_without_pose": 3}
    for f in frames:
        nearest_gt = gt[np.argmin(np.abs(gt - f.timestamp))]
        np.testing.assert_allclose(f.pose, _gt_pose(nearest_gt), atol=1e-5)
        np.testing.assert_allclose(f.depth, 1.5)


def test_max_difference_is_configurable(tmp_path):
    rgb = T0 + np.arange(4) / 30
    root = write_sequence(tmp_path / "seq", rgb, rgb + 0.015, T0 + np.arange(0, 0.2, 0.01))
    assert len(open_source(root, intrinsics=small_k())) == 4
    assert len(open_source(root, intrinsics=small_k(), max_difference=0.03)) == 4
    with pytest.raises(InvalidArgument, match="no colour frame has a depth frame"):
        open_source(root, intrinsics=small_k(), max_difference=0.01)


def test_quaternion_pose_and_bad_quaternion():
    r = Rotation.from_euler("xyz", [10, -40, 70], degrees=True)
    p = quaternion_pose(np.array([1.0, 2, 3]), r.as_quat())
    np.testing.assert_allclose(p[:3, :3], r.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(p[:3, 3], [1, 2, 3])
    scaled = quaternion_pose(np.zeros(3), 2 * r.as_quat())     # not a unit quaternion
    assert not np.allclose(scaled[:3, :3].T @ scaled[:3, :3], np.eye(3), atol=1e-2)


def test_bad_ground_truth_line_names_file_and_line(tmp_path):
    rgb = T0 + np.arange(3) / 30
    root = write_sequence(tmp_path / "seq", rgb, rgb, rgb)
    lines = (root / "groundtruth.txt").read_text().splitlines()
    lines[3] = lines[3].rsplit(" ", 4)[0] + " nan 0 0 1"       # the second pose, on line 4
    (root / "groundtruth.txt").write_text("\n".join(lines) + "\n")
    src = open_source(root, intrinsics=small_k(), max_skip_fraction=0.5)
    assert len(list(src.frames())) == 2
    assert "groundtruth.txt line 4" in src.skipped[0].reason
    (root / "groundtruth.txt").unlink()
    with pytest.raises(InvalidArgument, match="ground-truth poses") as e:
        open_source(root)
    assert e.value.path == str(root / "groundtruth.txt")


def test_single_frames_of_three_datasets(shared_data):
    folder = shared_data / "rgbd-single-frames"
    src = open_source(folder)
    assert src.format == "rgbd-frame" and len(src) == 3
    frames = {f.name: f for f in src.frames()}
    assert sorted(frames) == ["NYU_color", "SUN_color", "TUM_color"]
    for f in frames.values():
        assert f.color.shape == (480, 640, 3) and f.depth.shape == (480, 640)
        np.testing.assert_array_equal(f.pose, np.eye(4))
        valid = f.depth[f.depth > 0]
        assert 0.6 < valid.mean() < 0.95 * 10 and 0.7 < (f.depth > 0).mean() < 0.98
    assert frames["TUM_color"].intrinsics[0, 0] == 525
    assert frames["NYU_color"].intrinsics[0, 0] == pytest.approx(582.624, abs=1e-3)
    meta = src.meta["frames"]
    assert meta["NYU_color"]["depth_registered_to_color"] is False
    assert src.meta["world"] == "camera"
    one = open_source(folder / "SUN_color.jpg")
    assert len(one) == 1 and next(iter(one.frames())).name == "SUN_color"


@pytest.mark.parametrize("name", ["TUM", "NYU", "SUN"])
def test_single_frame_depth_agrees_with_open3d(shared_data, name):
    """Open3D decodes the same three formats (truncating far depth); where both have depth they
    agree to half a millimetre."""
    folder = shared_data / "rgbd-single-frames"
    color_file = next(folder.glob(f"{name}_color.*"))
    frame = next(iter(open_source(color_file).frames()))
    color = o3d.geometry.Image(frame.color)
    depth_file = next(folder.glob(f"{name}_depth.*"))
    raw = np.asarray(Image.open(depth_file)).astype(np.uint16)
    make = getattr(o3d.geometry.RGBDImage, f"create_from_{name.lower()}_format")
    theirs = np.asarray(make(color, o3d.geometry.Image(raw), convert_rgb_to_intensity=False).depth)
    both = (theirs > 0) & (frame.depth > 0)
    assert both.mean() > 0.6 and ((theirs > 0) & ~both).sum() == 0
    np.testing.assert_allclose(frame.depth[both], theirs[both], atol=5e-4)
