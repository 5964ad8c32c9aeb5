"""Stored geometry: the fused cloud split by owner (object, else room structure, else floor)
and voxel-downsampled per owner, colours averaged, as `PointSet`s keyed by node id."""
from __future__ import annotations

import numpy as np

from herodb.model import PointSet
from ingest.superpoints import unique_rows


def owners(floor_of_point: np.ndarray, room_point_idx: list[np.ndarray],
           object_point_idx: list[np.ndarray], floor_ids: list[int], room_ids: list[int],
           object_ids: list[int]) -> np.ndarray:
    """Node id owning each point: its object, else its room, else its floor."""
    owner = np.asarray(floor_ids, dtype=np.int64)[floor_of_point]
    for rid, idx in zip(room_ids, room_point_idx):
        owner[idx] = rid
    for oid, idx in zip(object_ids, object_point_idx):
        owner[idx] = oid
    return owner


def point_sets(xyz: np.ndarray, rgb: np.ndarray, owner: np.ndarray, voxel_size: float
               ) -> list[PointSet]:
    """One voxel-downsampled point set per owner (mean position and colour per voxel)."""
    if len(xyz) == 0:
        return []
    cells = np.floor(xyz / voxel_size).astype(np.int64)
    keys = np.column_stack([owner, cells])
    uniq, inverse = unique_rows(keys)
    count = np.bincount(inverse).astype(np.float64)[:, None]
    mean_xyz = np.stack([np.bincount(inverse, xyz[:, k]) for k in range(3)], 1) / count
    mean_rgb = np.stack([np.bincount(inverse, rgb[:, k].astype(np.float64))
                         for k in range(3)], 1) / count
    node = uniq[:, 0]
    starts = np.flatnonzero(np.r_[True, node[1:] != node[:-1]])
    ends = np.r_[starts[1:], len(node)]
    return [PointSet(int(node[a]), mean_xyz[a:b].astype(np.float32),
                     np.clip(np.rint(mean_rgb[a:b]), 0, 255).astype(np.uint8))
            for a, b in zip(starts, ends)]
