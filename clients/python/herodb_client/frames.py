"""Posed RGB-D frames as `FrameData` messages for `Client.ingest_frames`."""
from __future__ import annotations

import importlib.util
import io

import numpy as np

from herodb_client.pb import herodb_pb2 as pb


def frame_message(color: np.ndarray, depth: np.ndarray, intrinsics: np.ndarray,
                  pose: np.ndarray, *, timestamp: float = 0.0, name: str = "",
                  png: bool | None = None) -> pb.FrameData:
    """color: H x W x 3 uint8 RGB; depth: H x W metres (0/NaN invalid); intrinsics 3 x 3;
    pose 4 x 4 camera-to-world (OpenCV camera, world z up). PNG colour and 16-bit PNG
    millimetre depth (lossless, ~3x smaller; needs Pillow, `herodb-client[frames]`) or raw
    bytes with png=False; by default PNG where Pillow is installed."""
    color = np.ascontiguousarray(color, np.uint8)
    h, w = depth.shape
    if color.shape != (h, w, 3):
        raise ValueError(f"colour is {color.shape}, depth is {depth.shape}")
    mm = np.nan_to_num(np.asarray(depth, np.float64) * 1000.0, nan=0.0, posinf=0.0)
    mm = np.rint(mm).clip(0, 65535).astype(np.uint16)
    if png is None:
        png = importlib.util.find_spec("PIL") is not None
    if png:
        from PIL import Image
        cbuf, dbuf = io.BytesIO(), io.BytesIO()
        Image.fromarray(color).save(cbuf, format="PNG")
        Image.fromarray(mm).save(dbuf, format="PNG")
        color_bytes, cenc = cbuf.getvalue(), pb.COLOR_ENCODING_PNG
        depth_bytes, denc = dbuf.getvalue(), pb.DEPTH_ENCODING_PNG16
    else:
        color_bytes, cenc = color.tobytes(), pb.COLOR_ENCODING_RGB8
        depth_bytes, denc = mm.astype("<u2").tobytes(), pb.DEPTH_ENCODING_U16
    return pb.FrameData(width=w, height=h, color=color_bytes, color_encoding=cenc,
                        depth=depth_bytes, depth_encoding=denc, depth_scale=1000.0,
                        intrinsics=np.asarray(intrinsics, np.float64).reshape(-1).tolist(),
                        pose=np.asarray(pose, np.float64).reshape(-1).tolist(),
                        timestamp=float(timestamp or 0.0), name=name)
