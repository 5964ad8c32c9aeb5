"""Orientation along a path: each waypoint faces the next one (the last keeps the heading of the
segment that reaches it), as a yaw about z and as a unit quaternion (x, y, z, w), the way ROS
`geometry_msgs/Pose` carries it."""
from __future__ import annotations

import math

import numpy as np


def path_yaws(waypoints: np.ndarray) -> np.ndarray:
    """Heading (radians, about +z from +x) at each of the N x 3 waypoints; zero-length segments
    keep the previous heading (0 before any)."""
    xy = np.asarray(waypoints, dtype=np.float64).reshape(-1, 3)[:, :2].tolist()
    yaw = [0.0] * len(xy)      # plain floats: a path is short, numpy per step costs more
    heading, first = 0.0, None
    for i, ((x0, y0), (x1, y1)) in enumerate(zip(xy, xy[1:])):
        if math.hypot(x1 - x0, y1 - y0) > 1e-9:
            heading = math.atan2(y1 - y0, x1 - x0)
            first = i if first is None else first
        yaw[i] = heading
    if xy:
        yaw[-1] = heading
    if first:       # a stationary start takes the first real heading
        yaw[:first] = [yaw[first]] * first
    return np.array(yaw, np.float64)


def path_poses(waypoints: np.ndarray) -> np.ndarray:
    """N x 7 poses (x, y, z, qx, qy, qz, qw) along the waypoints."""
    pts = np.asarray(waypoints, dtype=np.float64).reshape(-1, 3)
    half = path_yaws(pts) / 2
    poses = np.zeros((len(pts), 7))
    poses[:, :3] = pts
    poses[:, 5], poses[:, 6] = np.sin(half), np.cos(half)
    return poses
