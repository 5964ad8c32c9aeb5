"""Bad input: a clear InvalidArgument naming file and field, or bad frames skipped and counted
(never silently), refused above the allowed fraction. Broken copies live in tmp dirs."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from herodb.errors import InvalidArgument
from ingest.sources import open_source

STEM = "frame-000012"


def _frames(root):
    return root / "frames"


def _skip_one(root, **options):
    src = open_source(root, **options)
    frames = list(src.frames())
    assert len(frames) == len(src) - 1
    assert [s.name for s in src.skipped] == [STEM]
    return src.skipped[0].reason


def test_missing_depth_file_is_skipped_and_counted(seven_copy):
    root = seven_copy(10)
    (_frames(root) / f"{STEM}.depth.png").unlink()
    reason = _skip_one(root)
    assert f"{STEM}.depth.png" in reason and "'depth'" in reason and "missing" in reason


def test_depth_size_differs_from_colour(seven_copy):
    root = seven_copy(10)
    Image.fromarray(np.full((240, 320), 1000, np.uint16)).save(_frames(root) / f"{STEM}.depth.png")
    reason = _skip_one(root)
    assert "320 x 240" in reason and f"{STEM}.depth.png" in reason


def test_nan_pose(seven_copy):
    root = seven_copy(10)
    pose = np.loadtxt(_frames(root) / f"{STEM}.pose.txt")
    pose[0, 3] = np.nan
    np.savetxt(_frames(root) / f"{STEM}.pose.txt", pose)
    reason = _skip_one(root)
    assert "NaN" in reason and f"{STEM}.pose.txt" in reason and "'pose'" in reason


def test_non_rigid_pose(seven_copy):
    root = seven_copy(10)
    pose = np.loadtxt(_frames(root) / f"{STEM}.pose.txt")
    pose[:3, :3] *= 1.5
    np.savetxt(_frames(root) / f"{STEM}.pose.txt", pose)
    assert "not rigid" in _skip_one(root)


def test_unreadable_image(seven_copy):
    root = seven_copy(10)
    (_frames(root) / f"{STEM}.color.jpg").write_bytes(b"this is not a jpeg")
    reason = _skip_one(root)
    assert "unreadable" in reason and f"{STEM}.color.jpg" in reason and "'color'" in reason


@pytest.mark.parametrize("k, words", [
    ([[-585, 0, 320], [0, 585, 240], [0, 0, 1]], "positive"),
    ([[585, 0, 5000], [0, 585, 240], [0, 0, 1]], "outside"),
    ([[1, 0, 320], [0, 1, 240], [0, 0, 1]], "field of view"),
    ([[585, 0, 320], [0, 585, 240], [0, 1, 1]], "rows"),
])
def test_impossible_intrinsics_refused_at_open(seven_copy, k, words):
    root = seven_copy(3)
    np.savetxt(root / "camera-intrinsics.txt", np.array(k, dtype=float))
    with pytest.raises(InvalidArgument, match=words) as e:
        open_source(root)
    assert e.value.field == "intrinsics" and e.value.path == str(root / "camera-intrinsics.txt")


def test_too_many_bad_frames_refused(seven_copy):
    root = seven_copy(10)
    for p in sorted(_frames(root).glob("*.depth.png"))[:3]:      # 3 of 10 > 20 %
        p.unlink()
    src = open_source(root)
    with pytest.raises(InvalidArgument, match="3 of 10 frames are bad") as e:
        list(src.frames())
    assert e.value.field == "frames"
    assert len(list(open_source(root, max_skip_fraction=0.5).frames())) == 7


def test_strict_mode_raises_the_first_bad_frame(seven_copy):
    root = seven_copy(10)
    (_frames(root) / f"{STEM}.pose.txt").unlink()
    with pytest.raises(InvalidArgument, match="1 of 10") as e:
        list(open_source(root, max_skip_fraction=0.0).frames())
    assert f"{STEM}.pose.txt" in str(e.value)


def test_frames_are_read_lazily(seven_copy):
    root = seven_copy(5)
    frames = open_source(root, max_skip_fraction=0.5).frames()
    assert len(frames) == 5
    first = next(frames)
    (_frames(root) / "frame-000004.color.jpg").unlink()      # after opening: still noticed
    rest = list(frames)
    assert first.name == "frame-000000" and len(rest) == 3


def test_single_frame_source_raises_its_own_error(shared_data, tmp_path):
    src = shared_data / "rgbd-single-frames"
    (tmp_path / "TUM_color.png").write_bytes((src / "TUM_color.png").read_bytes())
    Image.fromarray(np.zeros((10, 10), np.uint16)).save(tmp_path / "TUM_depth.png")
    with pytest.raises(InvalidArgument) as e:
        list(open_source(tmp_path / "TUM_color.png").frames())
    assert e.value.field == "depth" and e.value.path == str(tmp_path / "TUM_depth.png")


def test_missing_path_unknown_layout_and_unknown_option(seven, tmp_path):
    with pytest.raises(InvalidArgument, match="no such file"):
        open_source(tmp_path / "nowhere")
    with pytest.raises(InvalidArgument, match="cannot tell the layout"):
        open_source(tmp_path)
    with pytest.raises(InvalidArgument, match="strid") as e:
        open_source(seven, strid=2)
    assert e.value.field == "options"
    with pytest.raises(InvalidArgument) as e:
        open_source(seven, stride=0)
    assert e.value.field == "stride"
