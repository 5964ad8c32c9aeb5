"""Plain dicts with the fields of ROS 2 messages (no ROS install needed): hand them to
`rosidl_runtime_py.set_message_fields` or a rosbridge, or build the messages by hand.

    path = client.plan_path("house", (1, 1, 0), (6, 4, 0))
    nav_msgs_path = ros.path(path)                    # nav_msgs/Path
    grid = ros.occupancy_grid(client.get_floor_map("house"))   # nav_msgs/OccupancyGrid
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np

from herodb_client.types import FloorMap, PathResult


def header(frame_id: str, stamp: float | None = None) -> dict[str, Any]:
    """std_msgs/Header; stamp in seconds (now when None)."""
    t = time.time() if stamp is None else float(stamp)
    sec = int(np.floor(t))
    return {"stamp": {"sec": sec, "nanosec": int(round((t - sec) * 1e9)) % 1_000_000_000},
            "frame_id": frame_id}


def pose(p: np.ndarray) -> dict[str, Any]:
    """geometry_msgs/Pose from (x, y, z, qx, qy, qz, qw)."""
    x, y, z, qx, qy, qz, qw = (float(v) for v in p)
    return {"position": {"x": x, "y": y, "z": z},
            "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}}


def path(result: PathResult, stamp: float | None = None) -> dict[str, Any]:
    """nav_msgs/Path: one geometry_msgs/PoseStamped per waypoint, facing the next one."""
    h = header(result.frame_id, stamp)
    return {"header": h, "poses": [{"header": h, "pose": pose(p)} for p in result.poses]}


def occupancy_grid(fmap: FloorMap, stamp: float | None = None) -> dict[str, Any]:
    """nav_msgs/OccupancyGrid: row-major int8 cells from the origin, -1/0/100."""
    h = header(fmap.frame_id, stamp)
    return {"header": h,
            "info": {"map_load_time": h["stamp"], "resolution": float(fmap.resolution),
                     "width": int(fmap.width), "height": int(fmap.height),
                     "origin": pose(fmap.origin)},
            "data": fmap.data.reshape(-1).astype(int).tolist()}
