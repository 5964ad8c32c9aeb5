"""ScanNet: exported RGB-D frames (format `scannet`) and labelled point clouds
(format `scannet-pointcloud`).

`scannet`, the layout of ScanNet's SensReader export:

    <root>/color/<N>.jpg              colour (1296 x 968 in ScanNet)
    <root>/depth/<N>.png              uint16 millimetres, 0 invalid (640 x 480)
    <root>/pose/<N>.txt               4 x 4 camera-to-world, OpenCV axes; "-inf" when tracking was
                                      lost (such frames are skipped and counted)
    <root>/intrinsic/intrinsic_depth.txt (4 x 4; else intrinsic_color.txt)
    <root>/<scene>.txt                optional; its "axisAlignment = ..." 4 x 4 is applied to
                                      the poses (`axis_align=True`), giving the axis-aligned frame
                                      of the `_vert_all.npy` clouds

Frames are ordered by N. The intrinsics are the depth camera's; colour is resized to the depth
resolution (ScanNet's colour and depth are registered up to that resize). ScanNet worlds are
z up (gravity-aligned scans).

`scannet-pointcloud`: a folder (or the file itself) with `<scene>_vert_all.npy` (N x 6: x y z
metres, axis-aligned, z up; r g b 0-255) and, beside it, `<scene>_sem_label_all.npy` (NYU40 ids,
0 unannotated) and `<scene>_ins_label_all.npy` (instance ids, 0 none); or a `.ply` whose vertices
carry `label` (NYU40 id, as in `*_vh_clean_2.labels.ply`) and optionally `instance`/`objectId`.
Label names are the NYU40 class names of `scannetv2-labels.combined.tsv`, looked for beside the
cloud and one folder up. `<scene>_bbox.npy` (K x 7: centre, size, NYU40 id) when present is
`meta["boxes"]`.
"""
from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np

from herodb.errors import InvalidArgument

from . import register
from .base import PointCloud
from .images import read_depth
from .pointcloud import PointCloudSource, check_cloud, ply_xyz_rgb
from .ply import read_ply_vertices, vertex_properties
from .sequence import FrameFiles, FrameSequence, read_matrix_txt

FORMAT = "scannet"
FORMAT_POINTCLOUD = "scannet-pointcloud"
DEPTH_SCALE = 1000.0
LABELS_TSV = "scannetv2-labels.combined.tsv"
_ALIGN = re.compile(r"^axisAlignment\s*=\s*(.+)$", re.MULTILINE)


# ---- frames -------------------------------------------------------------------------------

def detect(path: Path) -> bool:
    return path.is_dir() and all((path / d).is_dir() for d in ("color", "depth", "pose"))


def _numbered(folder: Path, suffix: str) -> dict[int, Path]:
    return {int(p.stem): p for p in folder.glob(f"*{suffix}") if p.stem.isdigit()}


def _axis_alignment(root: Path) -> tuple[np.ndarray | None, str | None]:
    for txt in sorted(root.glob("*.txt")):
        m = _ALIGN.search(txt.read_text(errors="replace"))
        if m:
            try:
                values = np.array([float(v) for v in m.group(1).split()])
            except ValueError:
                values = np.array([])
            if values.shape != (16,):
                raise InvalidArgument("axisAlignment must be 16 numbers", path=str(txt),
                                      field="axisAlignment")
            return values.reshape(4, 4), str(txt)
    return None, None


def _intrinsics(root: Path) -> tuple[np.ndarray, str]:
    for name in ("intrinsic_depth.txt", "intrinsic_color.txt"):
        p = root / "intrinsic" / name
        if p.is_file():
            m = read_matrix_txt(p, "intrinsics")
            if m.shape not in ((4, 4), (3, 3)):
                raise InvalidArgument(f"intrinsics must be 4 x 4 or 3 x 3, got {m.shape}",
                                      path=str(p), field="intrinsics")
            return m[:3, :3], str(p)
    raise InvalidArgument("file is missing (nor intrinsic_color.txt)",
                          path=str(root / "intrinsic" / "intrinsic_depth.txt"), field="intrinsics")


def open_scannet(path: Path, *, axis_align: bool = True, stride: int = 1,
                 max_frames: int | None = None, max_skip_fraction: float = 0.2) -> FrameSequence:
    root = Path(path)
    colors = _numbered(root / "color", ".jpg") or _numbered(root / "color", ".png")
    depths = _numbered(root / "depth", ".png")
    files = [FrameFiles(name=str(n), color=colors[n],
                        depth=depths.get(n, root / "depth" / f"{n}.png"),
                        pose=root / "pose" / f"{n}.txt") for n in sorted(colors)]
    intrinsics, k_source = _intrinsics(root)
    align, align_source = _axis_alignment(root) if axis_align else (None, None)
    return FrameSequence(
        FORMAT, root, files, intrinsics=intrinsics, intrinsics_source=k_source,
        read_depth=lambda p: read_depth(p, DEPTH_SCALE), world=align, color_to_depth_size=True,
        meta={"dataset": "ScanNet", "depth_scale": DEPTH_SCALE, "up": "z",
              "axis_alignment": align_source, "depth_registered_to_color": True},
        stride=stride, max_frames=max_frames, max_skip_fraction=max_skip_fraction)


# ---- labelled point clouds ----------------------------------------------------------------

def _vert_file(path: Path) -> Path | None:
    if path.is_file() and path.name.endswith("_vert_all.npy"):
        return path
    if path.is_dir():
        found = sorted(path.glob("*_vert_all.npy"))
        return found[0] if found else None
    return None


def detect_pointcloud(path: Path) -> bool:
    if path.is_file() and path.suffix == ".ply":
        return "label" in vertex_properties(path)
    return _vert_file(path) is not None


def read_label_names(tsv: Path) -> dict[int, str]:
    """NYU40 id -> NYU40 class name from ScanNet's label table."""
    names: dict[int, str] = {}
    with tsv.open(newline="") as f:
        for number, row in enumerate(csv.DictReader(f, delimiter="\t"), start=2):
            try:
                nyu40 = int(row["nyu40id"])
            except (KeyError, TypeError, ValueError):
                raise InvalidArgument(f"line {number}: no integer nyu40id", path=str(tsv),
                                      field="nyu40id") from None
            names[nyu40] = row["nyu40class"]
    return names


def _labels(path: Path, n: int, field: str) -> np.ndarray:
    if not path.is_file():
        raise InvalidArgument("file is missing", path=str(path), field=field)
    a = np.load(path)
    if a.shape != (n,):
        raise InvalidArgument(f"expected {n} labels (one per point), got shape {a.shape}",
                              path=str(path), field=field)
    if a.size and (a.min() < 0 or a.max() > np.iinfo(np.int32).max):
        raise InvalidArgument("labels out of int32 range", path=str(path), field=field)
    return a.astype(np.int32)


def open_scannet_pointcloud(path: Path) -> PointCloudSource:
    p = Path(path)
    meta: dict = {"dataset": "ScanNet", "up": "z"}
    if p.suffix == ".ply":
        vertices = read_ply_vertices(p)
        xyz, rgb = ply_xyz_rgb(vertices, p)
        semantic = vertices["label"].astype(np.int32)
        inst_key = next((k for k in ("instance", "objectId") if k in vertices), None)
        instance = None if inst_key is None else vertices[inst_key].astype(np.int32)
        folder = p.parent
    else:
        vert = _vert_file(p)
        if vert is None:
            raise InvalidArgument("no <scene>_vert_all.npy here", path=str(p))
        a = np.load(vert)
        if a.ndim != 2 or a.shape[1] != 6:
            raise InvalidArgument(f"expected N x 6 (x y z r g b), got shape {a.shape}",
                                  path=str(vert), field="shape")
        xyz, rgb = check_cloud(a[:, :3], a[:, 3:], vert)
        stem = vert.name[: -len("_vert_all.npy")]
        folder = vert.parent
        semantic = _labels(folder / f"{stem}_sem_label_all.npy", len(xyz), "semantic")
        instance = _labels(folder / f"{stem}_ins_label_all.npy", len(xyz), "instance")
        boxes = folder / f"{stem}_bbox.npy"
        if boxes.is_file():
            meta["boxes"] = np.load(boxes)
        meta["scene"] = stem
    tsv = next((t for t in (folder / LABELS_TSV, folder.parent / LABELS_TSV) if t.is_file()), None)
    names = read_label_names(tsv) if tsv else {}
    meta.update(n_points=len(xyz), label_names_source=str(tsv) if tsv else None)
    return PointCloudSource(FORMAT_POINTCLOUD, p, PointCloud(
        xyz=xyz, rgb=rgb, semantic=semantic, instance=instance, label_names=names), meta)


register(FORMAT, detect, open_scannet)
register(FORMAT_POINTCLOUD, detect_pointcloud, open_scannet_pointcloud)
