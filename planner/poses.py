"""Orientation along a path: each waypoint faces the next one (the last keeps the heading of the
segment that reaches it), as a yaw about z and as a unit quaternion (x, y, z, w), the way ROS
`geometry_msgs/Pose` carries it."""
from __future__ import annotations

import math

import numpy as np


def path_yaws(waypoints: np.ndarray) -> np.ndarray:
    """Heading (radians, about +z from +x) at each of the N x 3 waypoints; zero-length segments
    keep the previous heading (0 before any)."""
    return np.array(_yaws(_points(waypoints)), np.float64)


def pose_rows(waypoints: np.ndarray) -> list[tuple[float, ...]]:
    """`path_poses` as plain floats, one (x, y, z, qx, qy, qz, qw) tuple a waypoint (what a
    message is built from, with no array round trip)."""
    xyz = _points(waypoints)
    return [(x, y, z, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
            for (x, y, z), yaw in zip(xyz, _yaws(xyz))]


def path_poses(waypoints: np.ndarray) -> np.ndarray:
    """N x 7 poses (x, y, z, qx, qy, qz, qw) along the waypoints."""
    return np.array(pose_rows(waypoints), np.float64).reshape(-1, 7)


def _points(waypoints: np.ndarray) -> list[list[float]]:
    return np.asarray(waypoints, dtype=np.float64).reshape(-1, 3).tolist()


def _yaws(xyz: list[list[float]]) -> list[float]:
    yaw = [0.0] * len(xyz)      # plain floats: a path is short, numpy per step costs more
    heading, first = 0.0, None
    for i, ((x0, y0, _), (x1, y1, _)) in enumerate(zip(xyz, xyz[1:])):
        if math.hypot(x1 - x0, y1 - y0) > 1e-9:
            heading = math.atan2(y1 - y0, x1 - x0)
            first = i if first is None else first
        yaw[i] = heading
    if xyz:
        yaw[-1] = heading
    if first:       # a stationary start takes the first real heading
        yaw[:first] = [yaw[first]] * first
    return yaw
