"""Orientation along a path: each waypoint faces the next one (the last keeps the heading of the
segment that reaches it), as a yaw about z and as a unit quaternion (x, y, z, w), the way ROS
`geometry_msgs/Pose` carries it."""
from __future__ import annotations

import numpy as np


def path_yaws(waypoints: np.ndarray) -> np.ndarray:
    """Heading (radians, about +z from +x) at each of the N x 3 waypoints; zero-length segments
    keep the previous heading (0 before any)."""
    pts = np.asarray(waypoints, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return np.zeros(0)
    d = np.diff(pts[:, :2], axis=0)
    moving = np.hypot(d[:, 0], d[:, 1]) > 1e-9
    yaw = np.zeros(len(pts))
    heading = 0.0
    for i in range(len(pts) - 1):
        if moving[i]:
            heading = float(np.arctan2(d[i, 1], d[i, 0]))
        yaw[i] = heading
    yaw[-1] = heading
    # a stationary start takes the first real heading
    first = np.flatnonzero(moving)
    if len(first):
        yaw[:first[0]] = yaw[first[0]]
    return yaw


def path_poses(waypoints: np.ndarray) -> np.ndarray:
    """N x 7 poses (x, y, z, qx, qy, qz, qw) along the waypoints."""
    pts = np.asarray(waypoints, dtype=np.float64).reshape(-1, 3)
    yaw = path_yaws(pts)
    quat = np.column_stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2),
                            np.cos(yaw / 2)])
    return np.hstack([pts, quat])
