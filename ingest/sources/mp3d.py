"""Matterport3D connectivity graphs (format `mp3d-connectivity`).

A path is one `<scan>_connectivity.json`, a folder of them (`scan=` picks one when there are
several), or the dataset folder holding `connectivity/`. The graph keeps the `included`
viewpoints, joined where `unobstructed` is set (either direction), at the camera position of
each viewpoint's pose. Floors: each viewpoint's floor height is its camera z minus its recorded
`height` above the floor; those heights are grouped into levels (see `_floor_levels`) and each
viewpoint takes the nearest level, 0 = lowest. The source has no frames and no point cloud.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from herodb.errors import FailedPrecondition, InvalidArgument

from . import register
from .base import Frame, NavGraphData, PointCloud, SkippedFrame

FORMAT = "mp3d-connectivity"
_SUFFIX = "_connectivity.json"
LEVEL_GAP = 0.25     # m: heights closer than this chain into one level candidate
LEVEL_MIN_SHARE = 0.05   # a level holds at least this share of the viewpoints (and 3 of them)
FLOOR_SEPARATION = 1.7   # m: levels closer than this are one floor (split levels, sunken rooms)


def _files(folder: Path) -> list[Path]:
    return sorted(folder.glob(f"*{_SUFFIX}"))


def _locate(path: Path, scan: str | None) -> Path:
    if path.is_file():
        if not path.name.endswith(_SUFFIX):
            raise InvalidArgument(f"not a Matterport3D connectivity file (expected *{_SUFFIX})", path=str(path))
        if scan is not None and path.name != scan + _SUFFIX:
            raise InvalidArgument(f"scan={scan!r} does not match this file", path=str(path))
        return path
    folder = path / "connectivity" if (path / "connectivity").is_dir() else path
    files = _files(folder)
    if not files:
        raise InvalidArgument(f"no *{_SUFFIX} files here", path=str(path))
    if scan is None:
        if len(files) > 1:
            raise InvalidArgument(f"{len(files)} scans here; pass scan= one of "
                                  f"{', '.join(f.name[:-len(_SUFFIX)] for f in files[:5])}, ...", path=str(path))
        return files[0]
    target = folder / (scan + _SUFFIX)
    if not target.is_file():
        raise InvalidArgument(f"no scan {scan!r} here", path=str(path), field="scan")
    return target


def _floor_levels(z: np.ndarray) -> np.ndarray:
    """Floor heights: chain sorted heights with gaps < LEVEL_GAP, keep chains holding enough
    viewpoints (stair viewpoints form thin chains and are dropped), merge chains within
    FLOOR_SEPARATION (count-weighted mean). Returns ascending levels."""
    zs = np.sort(z)
    cuts = np.flatnonzero(np.diff(zs) >= LEVEL_GAP) + 1
    chains = np.split(zs, cuts)
    need = max(3, int(np.ceil(LEVEL_MIN_SHARE * len(z))))
    big = [c for c in chains if len(c) >= need] or [max(chains, key=len)]
    levels: list[tuple[float, int]] = []   # (median, count)
    for c in big:
        m, k = float(np.median(c)), len(c)
        if levels and m - levels[-1][0] < FLOOR_SEPARATION:
            pm, pk = levels[-1]
            levels[-1] = ((pm * pk + m * k) / (pk + k), pk + k)
        else:
            levels.append((m, k))
    return np.array([m for m, _ in levels])


def read_connectivity(file: Path) -> NavGraphData:
    """Parse one connectivity file into NavGraphData (node order = file order of included viewpoints)."""
    try:
        records = json.loads(file.read_text())
    except (OSError, ValueError, RecursionError) as exc:   # ValueError: JSON, UTF-8
        raise InvalidArgument(f"cannot read connectivity JSON: {exc}", path=str(file)) from None
    if not isinstance(records, list) or not records:
        raise InvalidArgument("expected a non-empty JSON array of viewpoints", path=str(file))
    n_all = len(records)
    for i, r in enumerate(records):
        for key in ("image_id", "pose", "included", "unobstructed", "height"):
            if key not in r:
                raise InvalidArgument(f"viewpoint lacks {key!r}", path=str(file), row=i, field=key)
        if len(r["pose"]) != 16 or len(r["unobstructed"]) != n_all:
            raise InvalidArgument("pose must have 16 numbers and unobstructed one flag per viewpoint",
                                  path=str(file), row=i)
    keep = np.array([bool(r["included"]) for r in records])
    index = np.cumsum(keep) - 1
    pose = np.array([r["pose"] for r in records], dtype=np.float64).reshape(n_all, 4, 4)
    xyz = pose[keep, :3, 3]
    ground = xyz[:, 2] - np.array([float(r["height"]) for r, k in zip(records, keep) if k])
    unob = np.array([r["unobstructed"] for r in records], dtype=bool)
    unob = (unob | unob.T) & keep[:, None] & keep[None, :]
    a, b = np.nonzero(np.triu(unob, 1))
    levels = _floor_levels(ground)
    floor = np.argmin(np.abs(ground[:, None] - levels[None, :]), axis=1).astype(np.int64)
    return NavGraphData(ids=[r["image_id"] for r, k in zip(records, keep) if k], xyz=xyz,
                        edges=np.stack([index[a], index[b]], axis=1).astype(np.int64),
                        floor=floor, floor_heights=levels.tolist())


class MP3DConnectivitySource:
    format = FORMAT

    def __init__(self, path: Path, scan: str | None = None) -> None:
        self.file = _locate(Path(path), scan)
        self.path = str(self.file)
        self.scan = self.file.name[:-len(_SUFFIX)]
        self.meta: dict[str, Any] = {"scan": self.scan, "dataset": "Matterport3D"}
        self.skipped: list[SkippedFrame] = []
        self._graph: NavGraphData | None = None

    def nav_graph(self) -> NavGraphData:
        if self._graph is None:
            self._graph = read_connectivity(self.file)
        return self._graph

    def frames(self) -> Iterator[Frame]:
        raise FailedPrecondition("a Matterport3D connectivity graph has no frames; ingest its nav_graph()")

    def __len__(self) -> int:
        return 0

    def point_cloud(self) -> PointCloud:
        raise FailedPrecondition("a Matterport3D connectivity graph has no point cloud; ingest its nav_graph()")


def detect(path: Path) -> bool:
    if path.is_file():
        return path.name.endswith(_SUFFIX)
    return path.is_dir() and bool(_files(path) or _files(path / "connectivity"))


def open_mp3d(path: Path, scan: str | None = None, **options: Any) -> MP3DConnectivitySource:
    if options:
        raise InvalidArgument(f"unknown option(s) {', '.join(sorted(options))}; mp3d-connectivity takes scan=",
                              field=sorted(options)[0])
    return MP3DConnectivitySource(path, scan)


register(FORMAT, detect, open_mp3d)
