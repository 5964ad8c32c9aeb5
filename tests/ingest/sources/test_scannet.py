"""ScanNet labelled point clouds (real scene0000_00, and PLYs with label fields written from it)
and ScanNet frame exports (built in tmp from real 7-Scenes frames)."""
from __future__ import annotations

import shutil

import numpy as np
import pytest
from PIL import Image

from herodb.errors import InvalidArgument
from ingest.sources import open_source


@pytest.fixture(scope="module")
def scene(shared_data):
    return shared_data / "scannet-scene0000_00"


def write_ply(path, columns: dict[str, np.ndarray], binary=True, faces=0):
    """A PLY with one vertex property per column (dtype from the array) and `faces` empty faces."""
    types = {"f4": "float", "u1": "uchar", "u2": "ushort", "i4": "int"}
    n = len(next(iter(columns.values())))
    head = ["ply", f"format {'binary_little_endian' if binary else 'ascii'} 1.0",
            "comment written by the tests", f"element vertex {n}"]
    head += [f"property {types[a.dtype.str[1:]]} {k}" for k, a in columns.items()]
    head += [f"element face {faces}", "property list uchar int vertex_indices", "end_header"]
    table = np.zeros(n, [(k, "<" + a.dtype.str[1:]) for k, a in columns.items()])
    for k, a in columns.items():
        table[k] = a
    with open(path, "wb") as f:
        f.write(("\n".join(head) + "\n").encode())
        if binary:
            f.write(table.tobytes())
        else:
            for row in table:
                f.write((" ".join(str(v) for v in row) + "\n").encode())
    return path


def test_labelled_cloud_of_scene0000(scene):
    src = open_source(scene)
    assert src.format == "scannet-pointcloud" and len(src) == 0
    cloud = src.point_cloud()
    assert cloud.xyz.shape == (81369, 3) and cloud.rgb.dtype == np.uint8
    assert len(np.unique(cloud.semantic)) == 24 and len(np.unique(cloud.instance)) == 68
    assert cloud.label_names[1] == "wall" and cloud.label_names[2] == "floor"
    assert cloud.label_names[5] == "chair" and len(cloud.label_names) == 40
    extent = np.ptp(cloud.xyz, axis=0)
    assert 6 < extent[0] < 8 and 6 < extent[1] < 8 and 2.5 < extent[2] < 3.5
    floor = cloud.xyz[cloud.semantic == 2, 2]
    assert abs(np.median(floor)) < 0.1                        # z up, floor at 0
    assert src.meta["boxes"].shape == (27, 7)
    vert = np.load(scene / "scene0000_00_vert_all.npy")
    np.testing.assert_array_equal(cloud.rgb, vert[:, 3:].astype(np.uint8))


@pytest.mark.parametrize("binary", [True, False])
def test_ply_with_label_fields(scene, tmp_path, binary):
    vert = np.load(scene / "scene0000_00_vert_all.npy")[::50]
    sem = np.load(scene / "scene0000_00_sem_label_all.npy")[::50].astype(np.uint16)
    ins = np.load(scene / "scene0000_00_ins_label_all.npy")[::50].astype(np.int32)
    cols = {"x": vert[:, 0], "y": vert[:, 1], "z": vert[:, 2],
            **{c: vert[:, 3 + i].astype(np.uint8) for i, c in enumerate(("red", "green", "blue"))},
            "label": sem, "instance": ins}
    shutil.copy(scene / "scannetv2-labels.combined.tsv", tmp_path)
    ply = write_ply(tmp_path / "scene_vh_clean_2.labels.ply", cols, binary=binary, faces=0)
    src = open_source(ply)
    assert src.format == "scannet-pointcloud"
    cloud = src.point_cloud()
    np.testing.assert_allclose(cloud.xyz, vert[:, :3], atol=1e-6)
    np.testing.assert_array_equal(cloud.semantic, sem)
    np.testing.assert_array_equal(cloud.instance, ins)
    assert cloud.label_names[1] == "wall"


def test_label_arrays_must_match_points(scene, tmp_path):
    for name in ("vert_all", "ins_label_all"):
        shutil.copy(scene / f"scene0000_00_{name}.npy", tmp_path)
    np.save(tmp_path / "scene0000_00_sem_label_all.npy", np.zeros(10, np.uint32))
    with pytest.raises(InvalidArgument, match="expected 81369 labels") as e:
        open_source(tmp_path)
    assert e.value.field == "semantic"


def _export(root, seven, n=6, color_size=(1296, 968)):
    """A ScanNet SensReader export made of real 7-Scenes frames (colour upscaled as in ScanNet)."""
    for d in ("color", "depth", "pose", "intrinsic"):
        (root / d).mkdir(parents=True)
    poses = sorted((seven / "frames").glob("*.pose.txt"))[:n]
    for i, pose in enumerate(poses):
        stem = pose.name[: -len(".pose.txt")]
        Image.open(seven / "frames" / f"{stem}.color.jpg").resize(color_size).save(
            root / "color" / f"{i}.jpg")
        shutil.copy(seven / "frames" / f"{stem}.depth.png", root / "depth" / f"{i}.png")
        shutil.copy(pose, root / "pose" / f"{i}.txt")
    k = np.eye(4)
    k[:3, :3] = np.loadtxt(seven / "camera-intrinsics.txt")
    np.savetxt(root / "intrinsic" / "intrinsic_depth.txt", k)
    return root


def test_scannet_export(seven, tmp_path):
    root = _export(tmp_path / "scene0000_00", seven, n=12)
    align = np.eye(4)
    align[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    align[:3, 3] = [1.0, 2.0, 0.0]
    (root / "scene0000_00.txt").write_text(
        "axisAlignment = " + " ".join(f"{v:g}" for v in align.ravel()) + "\nnumColorFrames = 12\n")
    (root / "pose" / "10.txt").write_text("-inf -inf -inf -inf\n" * 4)   # tracking lost
    src = open_source(root)
    assert src.format == "scannet" and len(src) == 12
    frames = list(src.frames())
    assert [f.name for f in frames] == [str(i) for i in range(12) if i != 10]   # 10 < 2 numerically
    assert [s.name for s in src.skipped] == ["10"] and "NaN or infinite" in src.skipped[0].reason
    f = frames[1]
    assert f.color.shape == (480, 640, 3) and f.depth.shape == (480, 640)
    raw = np.loadtxt(seven / "frames" / "frame-000004.pose.txt")
    np.testing.assert_allclose(f.pose, align @ raw, atol=1e-3)   # rotation re-orthonormalised
    np.testing.assert_allclose(f.depth, np.asarray(Image.open(root / "depth/1.png")) / 1000.0)
    unaligned = next(iter(open_source(root, axis_align=False).frames()))
    np.testing.assert_allclose(unaligned.pose, np.loadtxt(root / "pose/0.txt"), atol=1e-3)


def test_scannet_export_without_intrinsics(seven, tmp_path):
    root = _export(tmp_path / "scan", seven, n=2)
    (root / "intrinsic" / "intrinsic_depth.txt").unlink()
    with pytest.raises(InvalidArgument, match="intrinsic_depth.txt") as e:
        open_source(root)
    assert e.value.field == "intrinsics"
