"""The Open3D reconstruction layout, built in tmp from real 7-Scenes frames."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from herodb.errors import InvalidArgument
from ingest.sources import open_source
from ingest.sources.geometry import up_to_z


def make_layout(root, seven, n=5, intrinsic_json=True):
    (root / "image").mkdir(parents=True)
    (root / "depth").mkdir()
    poses = sorted((seven / "frames").glob("*.pose.txt"))[:n]
    log = []
    for i, pose in enumerate(poses):
        stem = pose.name[: -len(".pose.txt")]
        shutil.copy(seven / "frames" / f"{stem}.color.jpg", root / "image" / f"{i:06d}.jpg")
        shutil.copy(seven / "frames" / f"{stem}.depth.png", root / "depth" / f"{i:06d}.png")
        log.append(f"{i} {i} {i + 1}")
        log += [" ".join(f"{v:.9f}" for v in row) for row in np.loadtxt(pose)]
    (root / "scene").mkdir()
    (root / "scene" / "trajectory.log").write_text("\n".join(log) + "\n")
    if intrinsic_json:
        k = np.loadtxt(seven / "camera-intrinsics.txt")
        (root / "camera_intrinsic.json").write_text(json.dumps(
            {"width": 640, "height": 480, "intrinsic_matrix": k.T.ravel().tolist()}))
    return root, poses


def test_open3d_layout(seven, tmp_path):
    root, poses = make_layout(tmp_path / "o3d", seven)
    src = open_source(root)
    assert src.format == "open3d" and len(src) == 5
    frames = list(src.frames())
    assert frames[2].intrinsics[0, 0] == 585 and frames[2].depth.dtype == np.float32
    np.testing.assert_allclose(frames[2].pose, up_to_z("-y") @ np.loadtxt(poses[2]), atol=1e-3)
    as_is = list(open_source(root, up="z").frames())
    np.testing.assert_allclose(as_is[3].pose, np.loadtxt(poses[3]), atol=1e-3)


def test_primesense_default_and_depth_scale(seven, tmp_path):
    root, _ = make_layout(tmp_path / "o3d", seven, n=2, intrinsic_json=False)
    f = next(iter(open_source(root, depth_scale=500.0).frames()))
    np.testing.assert_allclose(f.intrinsics, [[525, 0, 319.5], [0, 525, 239.5], [0, 0, 1]])
    ref = next(iter(open_source(root).frames()))
    np.testing.assert_allclose(f.depth, 2 * ref.depth)


def test_malformed_trajectory(seven, tmp_path):
    root, _ = make_layout(tmp_path / "o3d", seven, n=3)
    log = root / "scene" / "trajectory.log"
    lines = log.read_text().splitlines()
    log.write_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(InvalidArgument, match="multiple of 5") as e:
        open_source(root)
    assert e.value.path == str(log)
    lines[7] = "1 0 oops 0"
    log.write_text("\n".join(lines) + "\n")
    with pytest.raises(InvalidArgument, match="line 6"):
        open_source(root)
