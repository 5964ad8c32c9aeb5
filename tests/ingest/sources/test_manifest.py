"""The generic manifest: real 7-Scenes frames described with other pose conventions must come
back as the 7-Scenes reader gives them."""
from __future__ import annotations

import json

import numpy as np
import pytest

from herodb.errors import InvalidArgument
from ingest.sources import open_source
from ingest.sources.geometry import Y_UP_TO_Z_UP, opengl_to_opencv


@pytest.fixture(scope="module")
def reference(seven):
    frames = iter(open_source(seven).frames())
    return [next(frames) for _ in range(4)]


def _entries(seven, reference):
    return [{"color": str(seven / "frames" / f"{f.name}.color.jpg"),
             "depth": str(seven / "frames" / f"{f.name}.depth.png"), "timestamp": i / 7.5,
             "name": f.name}
            for i, f in enumerate(reference)]


def test_w2c_opengl_y_up_round_trip(seven, reference, tmp_path):
    entries = _entries(seven, reference)
    for e, f in zip(entries, reference):
        in_y_up = np.linalg.inv(Y_UP_TO_Z_UP) @ f.pose               # c2w, y-up world
        e["pose"] = np.linalg.inv(opengl_to_opencv(in_y_up)).tolist()  # w2c of a GL camera
    manifest = {"name": "kitchen", "intrinsics": {"fx": 585, "fy": 585, "cx": 320, "cy": 240},
                "depth_scale": 1000, "depth_invalid": [0, 65535],
                "pose": {"direction": "w2c", "axes": "opengl", "up": "y-up"}, "frames": entries}
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    src = open_source(tmp_path)
    assert src.format == "manifest" and len(src) == 4 and src.meta["name"] == "kitchen"
    for got, want in zip(src.frames(), reference):
        np.testing.assert_allclose(got.pose, want.pose, atol=1e-9)
        np.testing.assert_array_equal(got.depth, want.depth)
        np.testing.assert_array_equal(got.color, want.color)
    assert [f.timestamp for f in src.frames()] == [0, 1 / 7.5, 2 / 7.5, 3 / 7.5]


def test_pose_files_and_per_frame_intrinsics(seven, reference, tmp_path):
    entries = _entries(seven, reference)
    for i, (e, f) in enumerate(zip(entries, reference)):
        np.savetxt(tmp_path / f"{i}.txt", f.pose)
        e["pose_file"] = f"{i}.txt"
        e["intrinsics"] = [[585, 0, 320], [0, 585, 240], [0, 0, 1]]
    (tmp_path / "capture.json").write_text(json.dumps({"frames": entries}))
    src = open_source(tmp_path / "capture.json")
    got = list(src.frames())
    np.testing.assert_allclose(got[3].pose, reference[3].pose, atol=1e-9)
    assert got[3].intrinsics[0, 2] == 320


@pytest.mark.parametrize("change, field", [
    (lambda m: m["frames"][1].pop("depth"), "frames[1].depth"),
    (lambda m: m["frames"][2].update(pose=[1, 2, 3]), "frames[2].pose"),
    (lambda m: m.update(pose={"direction": "sideways"}), "pose.direction"),
    (lambda m: m.update(depth_scale=0), "depth_scale"),
    (lambda m: m.pop("intrinsics"), "intrinsics"),
    (lambda m: m.update(intrinsics={"fx": 585, "fy": 585, "cx": 320}), "intrinsics"),
])
def test_manifest_errors_name_the_field(seven, reference, tmp_path, change, field):
    entries = _entries(seven, reference)
    for e, f in zip(entries, reference):
        e["pose"] = f.pose.tolist()
    manifest = {"intrinsics": [[585, 0, 320], [0, 585, 240], [0, 0, 1]], "frames": entries}
    change(manifest)
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(InvalidArgument) as e:
        open_source(tmp_path / "manifest.json")
    assert e.value.field == field and e.value.path == str(tmp_path / "manifest.json")


def test_nan_pose_in_manifest_is_skipped(seven, reference, tmp_path):
    entries = _entries(seven, reference)
    for e, f in zip(entries, reference):
        e["pose"] = f.pose.tolist()
    entries[1]["pose"][0][0] = float("nan")
    (tmp_path / "m.json").write_text(json.dumps(
        {"intrinsics": [[585, 0, 320], [0, 585, 240], [0, 0, 1]], "frames": entries}))
    src = open_source(tmp_path / "m.json", max_skip_fraction=0.25)
    assert len(list(src.frames())) == 3
    assert "frames[1].pose" in src.skipped[0].reason


def test_impossible_per_frame_intrinsics_skip_that_frame(seven, reference, tmp_path):
    entries = _entries(seven, reference)
    for e, f in zip(entries, reference):
        e["pose"] = f.pose.tolist()
        e["intrinsics"] = {"fx": 585, "fy": 585, "cx": 320, "cy": 240}
    entries[2]["intrinsics"]["cx"] = -5
    (tmp_path / "m.json").write_text(json.dumps({"frames": entries}))
    src = open_source(tmp_path / "m.json", max_skip_fraction=0.25)
    assert [f.name for f in src.frames()] == [reference[i].name for i in (0, 1, 3)]
    reason = src.skipped[0].reason
    assert "principal point" in reason and "'intrinsics'" in reason and "m.json" in reason
