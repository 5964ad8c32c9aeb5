"""Client-streamed RGB-D frames: decoding `FrameData` messages into `ingest` frames, and the
in-memory source the ingest pipeline reads them from."""
from __future__ import annotations

import io
from typing import Any, Iterator

import numpy as np
from PIL import Image

from herodb.errors import FailedPrecondition, InvalidArgument
from herodb_client.pb import herodb_pb2 as pb
from ingest.sources.base import Frame, NavGraphData, PointCloud, SkippedFrame
from ingest.sources.geometry import check_intrinsics, check_pose


def decode_frame(msg: pb.FrameData, index: int) -> Frame:
    """The frame of one message, or InvalidArgument naming the frame and field."""
    where = f"frame {index}" + (f" ({msg.name})" if msg.name else "")
    w, h = int(msg.width), int(msg.height)
    if not (0 < w <= 8192 and 0 < h <= 8192):
        raise InvalidArgument(f"{where}: width and height must be 1..8192, got {w} x {h}",
                              field="width")
    color = _color(msg, w, h, where)
    depth = _depth(msg, w, h, where)
    if len(msg.intrinsics) != 9:
        raise InvalidArgument(f"{where}: intrinsics need 9 values (3 x 3 row-major), got "
                              f"{len(msg.intrinsics)}", field="intrinsics")
    K = check_intrinsics(np.asarray(msg.intrinsics, np.float64).reshape(3, 3), w, h, where)
    if len(msg.pose) != 16:
        raise InvalidArgument(f"{where}: pose needs 16 values (4 x 4 row-major), got "
                              f"{len(msg.pose)}", field="pose")
    pose = check_pose(np.asarray(msg.pose, np.float64).reshape(4, 4), where)
    return Frame(index, color, depth, K, pose, timestamp=float(msg.timestamp),
                 name=msg.name or f"frame-{index:06d}")


def _color(msg: pb.FrameData, w: int, h: int, where: str) -> np.ndarray:
    enc = msg.color_encoding
    if enc == pb.COLOR_ENCODING_RGB8:
        if len(msg.color) != w * h * 3:
            raise InvalidArgument(f"{where}: RGB8 colour needs {w * h * 3} bytes, got "
                                  f"{len(msg.color)}", field="color")
        return np.frombuffer(msg.color, np.uint8).reshape(h, w, 3).copy()
    if enc in (pb.COLOR_ENCODING_PNG, pb.COLOR_ENCODING_JPEG):
        img = _open_image(msg.color, where, "color")
        arr = np.asarray(img.convert("RGB"))
        return _check_size(arr, w, h, where, "color")
    raise InvalidArgument(f"{where}: color_encoding is not set", field="color_encoding")


def _depth(msg: pb.FrameData, w: int, h: int, where: str) -> np.ndarray:
    enc, scale = msg.depth_encoding, msg.depth_scale or 1000.0
    if enc == pb.DEPTH_ENCODING_F32:
        if len(msg.depth) != w * h * 4:
            raise InvalidArgument(f"{where}: F32 depth needs {w * h * 4} bytes, got "
                                  f"{len(msg.depth)}", field="depth")
        depth = np.frombuffer(msg.depth, "<f4").reshape(h, w).astype(np.float32)
    elif enc == pb.DEPTH_ENCODING_U16:
        if len(msg.depth) != w * h * 2:
            raise InvalidArgument(f"{where}: U16 depth needs {w * h * 2} bytes, got "
                                  f"{len(msg.depth)}", field="depth")
        depth = np.frombuffer(msg.depth, "<u2").reshape(h, w).astype(np.float32) / scale
    elif enc == pb.DEPTH_ENCODING_PNG16:
        arr = np.asarray(_open_image(msg.depth, where, "depth"))
        depth = _check_size(arr, w, h, where, "depth").astype(np.float32) / scale
    else:
        raise InvalidArgument(f"{where}: depth_encoding is not set", field="depth_encoding")
    if scale <= 0 or not np.isfinite(scale):
        raise InvalidArgument(f"{where}: depth_scale must be positive", field="depth_scale")
    return depth


def _open_image(data: bytes, where: str, field: str) -> Image.Image:
    try:
        img = Image.open(io.BytesIO(data))
        img.load()
        return img
    except (OSError, ValueError) as exc:
        raise InvalidArgument(f"{where}: {field} is not a readable image: {exc}",
                              field=field) from None


def _check_size(arr: np.ndarray, w: int, h: int, where: str, field: str) -> np.ndarray:
    if arr.shape[:2] != (h, w):
        raise InvalidArgument(f"{where}: {field} is {arr.shape[1]} x {arr.shape[0]}, the frame "
                              f"says {w} x {h}", field=field)
    return arr


class ClientFrames:
    """A `Source` over frames a client streamed in (held in memory until the job runs)."""

    format = "client-frames"

    def __init__(self, frames: list[Frame], path: str = "client-frames") -> None:
        if not frames:
            raise InvalidArgument("the stream holds no frames (send a start message, then at "
                                  "least one frame)", field="frame")
        self._frames, self.path = frames, path
        self.meta: dict[str, Any] = {"frames": len(frames)}
        self.skipped: list[SkippedFrame] = []

    def frames(self) -> Iterator[Frame]:
        return iter(self._frames)

    def __len__(self) -> int:
        return len(self._frames)

    def point_cloud(self) -> PointCloud:
        raise FailedPrecondition("client-streamed frames have no point cloud of their own")

    def nav_graph(self) -> NavGraphData:
        raise FailedPrecondition("client-streamed frames have no navigation graph of their own")

