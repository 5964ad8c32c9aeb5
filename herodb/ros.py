"""ROS-shaped views of stored data (no ROS needed): occupancy grids in the
nav_msgs/OccupancyGrid cell convention, and the frame every coordinate is in."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from herodb.errors import NotFound

if TYPE_CHECKING:
    from herodb.model import FloorMap
    from herodb.scene import Scene

FRAME_ID = "map"          # the scene's world frame (metres, z up), as ROS names a global map
FREE, OCCUPIED, UNKNOWN = 0, 100, -1


def occupancy_data(fmap: "FloorMap") -> np.ndarray:
    """H x W int8 cells, row 0 at the origin's y: -1 unknown, 0 free, 100 occupied."""
    occ = np.asarray(fmap.occupancy)
    return np.where(occ == 0, FREE, np.where(occ == 1, OCCUPIED, UNKNOWN)).astype(np.int8)


def floor_of(scene: "Scene", floor_id: int | None) -> dict:
    """The floors row of `floor_id`, or of the lowest floor when None."""
    floors = sorted(scene.table("floors").to_pylist(), key=lambda f: f["level"])
    if floor_id is not None:
        floors = [f for f in floors if f["floor_id"] == int(floor_id)]
    if not floors:
        raise NotFound(f"scene {scene.name!r} v{scene.version} has no floor"
                       + (f" {floor_id}" if floor_id is not None else "s"))
    return floors[0]
