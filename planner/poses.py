"""Orientation along a path: each waypoint faces the next one (the last keeps the heading of the
segment that reaches it), as a yaw about z and as a unit quaternion (x, y, z, w), the way ROS
`geometry_msgs/Pose` carries it."""
from __future__ import annotations

import numpy as np


def path_yaws(waypoints: np.ndarray) -> np.ndarray:
    """Heading (radians, about +z from +x) at each of the N x 3 waypoints; zero-length segments
    keep the previous heading (0 before any)."""
    pts = np.asarray(waypoints, dtype=np.float64).reshape(-1, 3)
    d = np.diff(pts[:, :2], axis=0)
    moving = np.hypot(d[:, 0], d[:, 1]) > 1e-9
    if not moving.any():
        return np.zeros(len(pts))
    # each waypoint takes the last real heading so far; a stationary start takes the first
    last = np.maximum.accumulate(np.where(moving, np.arange(len(d)), -1))
    last[last < 0] = np.argmax(moving)
    yaw = np.empty(len(pts))
    yaw[:-1] = np.arctan2(d[last, 1], d[last, 0])
    yaw[-1] = yaw[-2]
    return yaw


def path_poses(waypoints: np.ndarray) -> np.ndarray:
    """N x 7 poses (x, y, z, qx, qy, qz, qw) along the waypoints."""
    pts = np.asarray(waypoints, dtype=np.float64).reshape(-1, 3)
    half = path_yaws(pts) / 2
    poses = np.zeros((len(pts), 7))
    poses[:, :3] = pts
    poses[:, 5], poses[:, 6] = np.sin(half), np.cos(half)
    return poses
