"""A posed RGB-D capture as a list of per-frame files, read lazily into `Frame`s.

Readers only find the files and state their conventions; `FrameSequence` does the rest:
selection (`stride`, `max_frames`), decoding, pose normalisation (see `geometry.normalise_pose`),
checks, and the bad-frame policy: a frame whose own files are bad (missing, unreadable, wrong
size, NaN or non-rigid pose) is skipped and recorded in `source.skipped` with the reason and a
logged warning; once more than `max_skip_fraction` of the selected frames are bad, iteration
stops with InvalidArgument (with one frame, the frame's own error). Source-wide problems (no
frames, impossible intrinsics) raise when the source is opened.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
from PIL import Image

from herodb.errors import FailedPrecondition, InvalidArgument

from .base import Frame, NavGraphData, PointCloud, SkippedFrame
from .geometry import check_intrinsics, check_pose, normalise_pose
from .images import check_same_size, read_color

log = logging.getLogger(__name__)


@dataclass
class FrameFiles:
    name: str
    color: Path
    depth: Path
    pose: np.ndarray | Path                # the pose as stored, or the text file holding it
    timestamp: float | None = None
    intrinsics: np.ndarray | None = None   # per-frame intrinsics, overriding the source's
    pose_where: str = ""                   # where an in-memory pose came from (file and line)


class Frames(Iterator[Frame]):
    """A lazy frame iterator whose length (frames that will be attempted) is known up front."""

    def __init__(self, frames: Iterator[Frame], n: int) -> None:
        self._frames, self._n = frames, n

    def __iter__(self) -> Frames:
        return self

    def __next__(self) -> Frame:
        return next(self._frames)

    def __len__(self) -> int:
        return self._n


def read_matrix_txt(path: Path, field: str) -> np.ndarray:
    """A matrix stored as whitespace-separated text (7-Scenes and ScanNet poses, intrinsics)."""
    if not path.is_file():
        raise InvalidArgument("file is missing", path=str(path), field=field)
    try:
        return np.loadtxt(path, dtype=np.float64, ndmin=2)
    except ValueError as e:
        raise InvalidArgument(f"unreadable matrix: {e}", path=str(path), field=field) from None


def read_pose_txt(path: Path) -> np.ndarray:
    return read_matrix_txt(path, "pose")


def check_selection(stride: int, max_frames: int | None, max_skip_fraction: float) -> None:
    if not isinstance(stride, int) or stride < 1:
        raise InvalidArgument(f"stride must be a positive integer, got {stride!r}", field="stride")
    if max_frames is not None and (not isinstance(max_frames, int) or max_frames < 1):
        raise InvalidArgument(f"max_frames must be a positive integer, got {max_frames!r}",
                              field="max_frames")
    if not 0 <= max_skip_fraction <= 1:
        raise InvalidArgument(f"max_skip_fraction must lie in [0, 1], got {max_skip_fraction!r}",
                              field="max_skip_fraction")


class FrameSequence:
    """A `Source` of frames. `read_depth(path)` gives metres (0 invalid); poses are stored as
    `direction` ("c2w"/"w2c") with camera `axes` ("opencv"/"opengl") and are left-multiplied by
    `world` (4 x 4) to make the world z up. With `color_to_depth_size`, colour images are resized
    to the depth resolution (for captures whose intrinsics are the depth camera's). With
    `uniform_size` every frame must have the size of the first (which the source-wide
    intrinsics are checked against)."""

    def __init__(self, format: str, path: Path, files: list[FrameFiles], *,
                 intrinsics: np.ndarray | None, intrinsics_source: str,
                 read_depth: Callable[[Path], np.ndarray],
                 direction: str = "c2w", axes: str = "opencv", world: np.ndarray | None = None,
                 color_to_depth_size: bool = False, uniform_size: bool = True,
                 meta: dict[str, Any] | None = None,
                 stride: int = 1, max_frames: int | None = None,
                 max_skip_fraction: float = 0.2) -> None:
        check_selection(stride, max_frames, max_skip_fraction)
        if not files:
            raise InvalidArgument(f"no frames found for format {format}", path=str(path))
        self.format, self.path = format, str(path)
        self.skipped: list[SkippedFrame] = []
        self._selected = list(enumerate(files))[::stride][:max_frames]
        self._read_depth = read_depth
        self._direction, self._axes = direction, axes
        self._world = np.eye(4) if world is None else world
        self._resize = color_to_depth_size
        self._max_skip_fraction = max_skip_fraction
        self._size = _probe_size([f.depth for _, f in self._selected]) if uniform_size else None
        if intrinsics is not None and self._size is not None:
            intrinsics = check_intrinsics(intrinsics, *self._size, intrinsics_source)
        self._intrinsics = intrinsics
        self.meta: dict[str, Any] = {
            "n_frames_total": len(files), "n_frames_selected": len(self._selected),
            "stride": stride, "max_frames": max_frames, "image_size": self._size,
            "intrinsics": None if intrinsics is None else intrinsics.tolist(),
            "intrinsics_source": intrinsics_source,
            "pose_as_stored": {"direction": direction, "axes": axes},
            "world_transform": self._world.tolist(), **(meta or {})}

    def __len__(self) -> int:
        return len(self._selected)

    def frames(self) -> Frames:
        return Frames(self._iterate(), len(self._selected))

    def point_cloud(self) -> PointCloud:
        raise FailedPrecondition(f"a {self.format} source has frames, not a point cloud; fuse "
                                 f"its frames instead")

    def nav_graph(self) -> NavGraphData:
        raise FailedPrecondition(f"a {self.format} source has no navigation graph")

    def _iterate(self) -> Iterator[Frame]:
        self.skipped = []
        limit = self._max_skip_fraction * len(self._selected)
        for index, files in self._selected:
            try:
                frame = self._load(index, files)
            except InvalidArgument as e:
                self.skipped.append(SkippedFrame(files.name, str(e)))
                log.warning("%s: skipping frame %s: %s", self.path, files.name, e)
                if len(self.skipped) > limit:
                    if len(self._selected) == 1:
                        raise
                    raise InvalidArgument(
                        f"{len(self.skipped)} of {len(self._selected)} frames are bad, more than "
                        f"{self._max_skip_fraction:.0%}; first: {self.skipped[0].reason}",
                        path=self.path, field="frames") from e
                continue
            yield frame
        if self.skipped:
            log.warning("%s: skipped %d of %d frames", self.path, len(self.skipped),
                        len(self._selected))

    def _load(self, index: int, f: FrameFiles) -> Frame:
        depth = self._read_depth(f.depth)
        if self._size is not None and depth.shape != self._size[::-1]:
            raise InvalidArgument(f"depth is {depth.shape[1]} x {depth.shape[0]}, the capture is "
                                  f"{self._size[0]} x {self._size[1]}", path=str(f.depth),
                                  field="depth")
        color = read_color(f.color, size=depth.shape[::-1] if self._resize else None)
        check_same_size(color, depth, f.color, f.depth)
        if isinstance(f.pose, Path):
            where, stored = str(f.pose), read_pose_txt(f.pose)
        else:
            where, stored = f.pose_where or f"{self.path} (frame {f.name})", f.pose
        stored = check_pose(stored, where)
        pose = normalise_pose(stored, direction=self._direction, axes=self._axes,
                              world=self._world)
        intrinsics = self._intrinsics
        if f.intrinsics is not None:
            intrinsics = check_intrinsics(f.intrinsics, depth.shape[1], depth.shape[0],
                                          f"{self.path} (frame {f.name})")
        if intrinsics is None:
            raise InvalidArgument(f"frame {f.name} has no intrinsics", path=self.path,
                                  field="intrinsics")
        return Frame(index=index, color=color, depth=depth, intrinsics=intrinsics, pose=pose,
                     timestamp=f.timestamp, name=f.name)


def _probe_size(depth_paths: list[Path]) -> tuple[int, int] | None:
    """(width, height) of the first readable depth image, read from its header only."""
    for p in depth_paths:
        if p.suffix == ".npy":
            try:
                shape = np.load(p, mmap_mode="r").shape
            except (OSError, ValueError):
                continue
            if len(shape) == 2:
                return shape[1], shape[0]
            continue
        try:
            with Image.open(p) as img:
                return img.size
        except (OSError, ValueError, SyntaxError):
            continue
    return None
