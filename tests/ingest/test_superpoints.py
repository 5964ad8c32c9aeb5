import numpy as np
import pytest

from herodb.errors import InvalidArgument
from ingest.superpoints import SuperpointConfig, _majority_merge, compute_superpoints


def _plane(lo, hi, z, step=0.02):
    x, y = np.meshgrid(np.arange(lo, hi, step), np.arange(lo, hi, step))
    return np.c_[x.ravel(), y.ravel(), np.full(x.size, z)]


def _box_sides(lo, hi, step=0.02):
    """The five visible faces of an axis-aligned box."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    g = lambda a, b: np.arange(a, b + 1e-9, step)
    pts = [np.array([[x, y, z1] for x in g(x0, x1) for y in g(y0, y1)])]
    for x in (x0, x1):
        pts.append(np.array([[x, y, z] for y in g(y0, y1) for z in g(z0, z1)]))
    for y in (y0, y1):
        pts.append(np.array([[x, y, z] for x in g(x0, x1) for z in g(z0, z1)]))
    return np.concatenate(pts)


def test_majority_rule_hand_checked():
    # supervoxel 0: 3 of 4 voxels in region 7 -> takes region 7, like supervoxel 1 (all in 7);
    # supervoxel 2: 2 of 4 in region 7 (not more than half) -> keeps its own label
    vccs = np.array([0, 0, 0, 0, 1, 1, 2, 2, 2, 2])
    region = np.array([7, 7, 7, -1, 7, 7, 7, 7, 3, -1])
    region = np.where(region == 7, 1, np.where(region == 3, 0, -1))
    merged = _majority_merge(vccs, region)
    assert merged[0] == merged[3] == merged[4] == merged[5]
    assert len(set(merged[6:])) == 1 and merged[6] != merged[0]
    assert len(np.unique(merged)) == 2


def test_floor_is_one_superpoint_and_box_is_separate():
    floor = _plane(-1.0, 1.0, 0.0)
    box = _box_sides((-0.2, -0.2, 0.02), (0.2, 0.2, 0.4))
    xyz = np.concatenate([floor, box])
    rgb = np.concatenate([np.full((len(floor), 3), 120), np.full((len(box), 3), 200)])
    rgb = rgb.astype(np.uint8)
    sps = compute_superpoints(xyz, rgb, SuperpointConfig())
    floor_labels = sps.labels[:len(floor)]
    values, counts = np.unique(floor_labels, return_counts=True)
    assert counts.max() > 0.9 * len(floor)           # region growing keeps the plane whole
    assert not np.isin(sps.labels[len(floor):][box[:, 2] > 0.1], values[counts.argmax()]).any()
    assert sps.labels.max() + 1 == sps.count and len(sps.labels) == len(xyz)
    # adjacency: the box top touches its sides (order 1) and reaches the floor by order 2
    e1, e2 = sps.edges(1), sps.edges(2)
    assert len(e2) >= len(e1) > 0
    assert {tuple(e) for e in e1} <= {tuple(e) for e in e2}


def test_scannet_superpoints_are_pure(scannet_cloud):
    pc = scannet_cloud
    sps = compute_superpoints(pc.xyz, pc.rgb, SuperpointConfig())
    assert 500 < sps.count < 10000
    keep = ~np.isin(pc.semantic, (0, 1, 2))
    lab, ins = sps.labels[keep], pc.instance[keep]
    pairs, counts = np.unique(np.c_[lab, ins], axis=0, return_counts=True)
    best = np.zeros(sps.count)
    np.maximum.at(best, pairs[:, 0], counts)
    purity = best.sum() / keep.sum()
    print(f"superpoints {sps.count}, instance purity {purity:.3f}")
    assert purity > 0.8


def test_bad_input():
    with pytest.raises(InvalidArgument, match="xyz"):
        compute_superpoints(np.zeros((0, 3)), np.zeros((0, 3), np.uint8), SuperpointConfig())
    with pytest.raises(InvalidArgument, match="rgb"):
        compute_superpoints(np.zeros((10, 3)), np.zeros((9, 3), np.uint8), SuperpointConfig())


def test_unoriented_given_normals_do_not_cancel_within_a_voxel():
    """Two points per voxel on a floor, given normals of opposite signs (as Open3D estimates
    them, unoriented): the voxel normals are still vertical and the floor stays one region."""
    floor = _plane(0, 1, 0.0)
    xyz = np.concatenate([floor, floor + [0.005, 0.005, 0.0]])
    # slightly tilted both ways: averaged as they come, the pair leaves a horizontal normal
    normals = np.tile([0.1, 0.0, 1.0], (len(xyz), 1)) / np.hypot(0.1, 1.0)
    normals[len(floor):, 2] *= -1
    rgb = np.full(xyz.shape, 128, np.uint8)
    sps = compute_superpoints(xyz, rgb, SuperpointConfig(), normals=normals)
    assert (np.abs(sps.voxel_normals[:, 2]) > 0.99).all()
    assert np.bincount(sps.labels).max() > 0.95 * len(xyz)
