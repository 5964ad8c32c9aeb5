"""The object stage's faster hot loops give identical outputs: the previous implementations
(kept here as references, verbatim but for names) against the current ones, on small real
inputs (a few 7-Scenes frames, a small generated house), down to every superpoint, merge and
object; and the points fusion's label votes against a brute-force per-voxel majority."""
from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ingest import objects, superpoints
from ingest.config import FusionConfig
from ingest.fusion import _backproject, fuse
from ingest.objects import build_objects
from ingest.sources import open_source
from ingest.superpoints import (SuperpointConfig, Superpoints, _contacts, _majority_merge,
                                _normals_curvature, _orient, unique_rows)

HOUSE = "synthetic:seed=1,rooms=3,mode=mixed,width=240,height=180,stride=8"


@pytest.fixture(scope="module", params=["7scenes", "house"])
def cloud(request, shared_data):
    if request.param == "7scenes":
        src = open_source(shared_data / "7scenes-redkitchen", stride=25)
    else:
        src = open_source(HOUSE)
    out = fuse(src.frames(), FusionConfig())
    out.label_names = dict(getattr(src, "label_names", None) or src.meta.get("label_names") or {})
    return out


# --- the previous implementations ------------------------------------------------------------

def _mean_by_ref(values, index, n):
    sums = np.zeros((n, values.shape[1]))
    np.add.at(sums, index, values)
    return sums / np.maximum(np.bincount(index, minlength=n), 1)[:, None]


def compute_superpoints_ref(xyz, rgb, config, normals=None, viewpoints=None):
    xyz = np.asarray(xyz, dtype=np.float64)
    keys = np.floor((xyz - xyz.min(axis=0)) / config.voxel_size).astype(np.int64)
    vox, voxel_of_point = np.unique(keys, axis=0, return_inverse=True)
    voxel_of_point = voxel_of_point.ravel()
    n_vox = len(vox)
    v_xyz = _mean_by_ref(xyz, voxel_of_point, n_vox)
    v_rgb = _mean_by_ref(rgb.astype(np.float64) / 255.0, voxel_of_point, n_vox)
    knn = min(config.knn, n_vox - 1)
    nbr = cKDTree(v_xyz).query(v_xyz, k=knn + 1)[1][:, 1:]
    v_norm, curvature = _normals_curvature(v_xyz, nbr)
    if normals is not None:
        # s14 changed what this builds, deliberately: point normals are aligned with the
        # voxel's PCA normal before the mean (unoriented normals cancelled within a voxel)
        given = np.asarray(normals, dtype=np.float64)
        given = np.where((np.einsum("ij,ij->i", given, v_norm[voxel_of_point]) < 0)[:, None],
                         -given, given)
        given = _mean_by_ref(given, voxel_of_point, n_vox)
        ok = np.linalg.norm(given, axis=1) > 1e-6
        v_norm[ok] = given[ok] / np.linalg.norm(given[ok], axis=1, keepdims=True)
    v_view = None
    if viewpoints is not None:
        seen = np.isfinite(viewpoints).all(axis=1)
        v_view = np.full((n_vox, 3), np.nan)
        hit = np.bincount(voxel_of_point[seen], minlength=n_vox) > 0
        v_view[hit] = _mean_by_ref(viewpoints[seen], voxel_of_point[seen], n_vox)[hit]
    v_norm = _orient(v_xyz, v_norm, v_view)
    rows = np.repeat(np.arange(len(nbr)), nbr.shape[1])
    cols = nbr.ravel()
    near = np.linalg.norm(v_xyz[rows] - v_xyz[cols], axis=1) <= 3.0 * config.voxel_size
    a = sp.coo_matrix((np.ones(near.sum(), dtype=np.int8), (rows[near], cols[near])),
                      shape=(len(nbr), len(nbr))).tocsr()
    adjacency = ((a + a.T) > 0).astype(np.int8).tocsr()
    vccs = _vccs_ref(v_xyz, v_rgb, v_norm, adjacency, config)
    region = _region_growing_ref(v_xyz, v_norm, curvature, adjacency, config)
    labels = _majority_merge(vccs, region)
    return Superpoints(labels=labels[voxel_of_point], count=int(labels.max()) + 1,
                       voxel_of_point=voxel_of_point, voxel_xyz=v_xyz, voxel_rgb=v_rgb,
                       voxel_normals=v_norm, voxel_labels=labels, adjacency=adjacency,
                       contacts=_contacts(labels, adjacency))


def _vccs_ref(xyz, rgb, normals, adjacency, cfg):
    cells = np.floor((xyz - xyz.min(axis=0)) / cfg.seed_resolution).astype(np.int64)
    _, cell = np.unique(cells, axis=0, return_inverse=True)
    cell = cell.ravel()
    centroid = _mean_by_ref(xyz, cell, cell.max() + 1)
    d = np.linalg.norm(xyz - centroid[cell], axis=1)
    order = np.lexsort((d, cell))
    seeds = order[np.r_[True, cell[order][1:] != cell[order][:-1]]]
    s_xyz, s_rgb, s_norm = xyz[seeds], rgb[seeds], normals[seeds]
    k = min(8, len(seeds))
    label = np.zeros(len(xyz), dtype=np.int64)
    for _ in range(cfg.vccs_iterations):
        cand = cKDTree(s_xyz).query(xyz, k=k)[1].reshape(len(xyz), k)
        dist = (cfg.spatial_weight * np.sum((xyz[:, None] - s_xyz[cand]) ** 2, axis=2)
                / cfg.seed_resolution ** 2
                + cfg.color_weight * np.sum((rgb[:, None] - s_rgb[cand]) ** 2, axis=2) / 0.1
                + cfg.normal_weight * (1 - np.abs(np.einsum("ij,ikj->ik", normals, s_norm[cand]))))
        label = cand[np.arange(len(xyz)), dist.argmin(axis=1)]
        used, label = np.unique(label, return_inverse=True)
        s_xyz = _mean_by_ref(xyz, label, len(used))
        s_rgb = _mean_by_ref(rgb, label, len(used))
        sign = np.sign(np.einsum("ij,ij->i", normals, s_norm[used][label]))[:, None]
        s_norm = _mean_by_ref(normals * np.where(sign == 0, 1, sign), label, len(used))
        s_norm /= np.maximum(np.linalg.norm(s_norm, axis=1, keepdims=True), 1e-12)
        k = min(8, len(used))
    a = adjacency.tocoo()
    d = xyz[a.col] - xyz[a.row]
    touching = np.linalg.norm(d, axis=1) <= np.sqrt(3) * cfg.voxel_size
    tangent = (np.abs(np.einsum("ij,ij->i", normals[a.row], d)) <= cfg.voxel_size) & \
        (np.abs(np.einsum("ij,ij->i", normals[a.col], d)) <= cfg.voxel_size)
    keep = touching | tangent
    same = keep & (label[a.row] == label[a.col])
    g = sp.coo_matrix((np.ones(same.sum()), (a.row[same], a.col[same])), shape=adjacency.shape)
    return connected_components(g, directed=False)[1]


def _region_growing_ref(xyz, normals, curvature, adjacency, cfg):
    a = adjacency.tocoo()
    cos = np.abs(np.einsum("ij,ij->i", normals[a.row], normals[a.col]))
    off = np.abs(np.einsum("ij,ij->i", normals[a.row], xyz[a.col] - xyz[a.row]))
    agree = (cos >= np.cos(np.radians(cfg.rg_angle_deg))) & (off <= cfg.voxel_size / 2)
    smooth = curvature <= cfg.rg_curvature
    both = agree & smooth[a.row] & smooth[a.col]
    g = sp.coo_matrix((np.ones(both.sum()), (a.row[both], a.col[both])), shape=adjacency.shape)
    region = connected_components(g, directed=False)[1]
    region[~smooth] = -1
    attach = agree & ~smooth[a.row] & smooth[a.col]
    if attach.any():
        r, c, w = a.row[attach], a.col[attach], cos[attach]
        best = np.lexsort((-w, r))
        first = best[np.r_[True, r[best][1:] != r[best][:-1]]]
        region[r[first]] = region[c[first]]
    sizes = np.bincount(region[region >= 0], minlength=region.max() + 1)
    small = (region >= 0) & (sizes[np.maximum(region, 0)] < cfg.rg_min_voxels)
    region[small] = -1
    return region


def progressive_merge_ref(n, edges, affinity, cfg, report=None):
    region = np.arange(n)
    join_sum, join_n = np.zeros(n), np.zeros(n)
    merges = []
    for th in np.linspace(cfg.merge_start, cfg.merge_end, cfg.merge_stages):
        joined = 0
        while True:
            r_edges = np.unique(np.sort(region[edges], axis=1), axis=0)
            r_edges = r_edges[r_edges[:, 0] != r_edges[:, 1]]
            if not len(r_edges):
                break
            n_reg = len(join_sum)
            member = sp.coo_matrix((np.ones(n), (region, np.arange(n))), shape=(n_reg, n)).tocsr()
            aff = affinity(r_edges, member)
            good = aff >= th
            if not good.any():
                break
            g = sp.coo_matrix((np.ones(good.sum()), (r_edges[good, 0], r_edges[good, 1])),
                              shape=(n_reg, n_reg))
            new = connected_components(g, directed=False)[1]
            n_new = new.max() + 1
            join_sum = (np.bincount(new, weights=join_sum, minlength=n_new)
                        + np.bincount(new[r_edges[good, 0]], weights=aff[good], minlength=n_new))
            join_n = (np.bincount(new, weights=join_n, minlength=n_new)
                      + np.bincount(new[r_edges[good, 0]], minlength=n_new))
            region = new[region]
            joined += int(good.sum())
        merges.append(joined)
    score = np.where(join_n > 0, join_sum / np.maximum(join_n, 1), 1.0)
    return region, score, merges


# --- the comparisons -------------------------------------------------------------------------

def _same_superpoints(a: Superpoints, b: Superpoints) -> None:
    assert a.count == b.count
    for name in ("labels", "voxel_of_point", "voxel_xyz", "voxel_rgb", "voxel_normals",
                 "voxel_labels"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for name in ("adjacency", "contacts"):
        assert (getattr(a, name) != getattr(b, name)).nnz == 0, name


def test_superpoints_identical_to_reference(cloud):
    cfg = SuperpointConfig()
    seen = objects._seen_from(cloud)
    new = superpoints.compute_superpoints(cloud.xyz, cloud.rgb, cfg, normals=cloud.normals,
                                          viewpoints=seen)
    ref = compute_superpoints_ref(cloud.xyz, cloud.rgb, cfg, normals=cloud.normals,
                                  viewpoints=seen)
    assert new.count > 50
    _same_superpoints(new, ref)


def test_objects_identical_to_reference(cloud, monkeypatch):
    new = build_objects(cloud)
    monkeypatch.setattr(objects, "compute_superpoints", compute_superpoints_ref)
    monkeypatch.setattr(objects, "progressive_merge", progressive_merge_ref)
    monkeypatch.setattr(objects, "unique_rows", lambda rows: tuple(
        x.ravel() if i else x for i, x in enumerate(np.unique(rows, axis=0, return_inverse=True))))
    ref = build_objects(cloud)
    assert len(new.objects) >= 5
    assert np.array_equal(new.labels, ref.labels)
    assert {k: v for k, v in new.stats.items() if k != "timings_s"} == \
        {k: v for k, v in ref.stats.items() if k != "timings_s"}
    for a, b in zip(new.objects, ref.objects, strict=True):
        assert np.array_equal(a.points_idx, b.points_idx)
        assert (a.score, a.label, a.n_points) == (b.score, b.label, b.n_points)
        assert [(v.view_index, v.n_visible, v.crops) for v in a.views] == \
            [(v.view_index, v.n_visible, v.crops) for v in b.views]


def test_unique_rows_is_numpy_unique_over_rows(cloud):
    rng = np.random.default_rng(0)
    cases = [np.floor(cloud.xyz / 0.03).astype(np.int64),          # negative coordinates too
             np.floor(cloud.xyz[:, :2] / 0.2).astype(np.int64),
             rng.integers(-2 ** 40, 2 ** 40, size=(500, 3)),          # box too big for one key
             np.zeros((0, 3), np.int64)]
    for rows in cases:
        uniq, inverse = np.unique(rows, axis=0, return_inverse=True)
        got_uniq, got_inverse = unique_rows(rows)
        assert np.array_equal(got_uniq, uniq) and np.array_equal(got_inverse, inverse.ravel())


def test_points_fusion_votes_are_the_per_voxel_majority():
    """Every voxel's label is the most frequent label of the pixels fused into it (the
    smallest one on a tie), counted here pixel by pixel."""
    src = open_source(HOUSE)
    frames = list(src.frames())[::3]
    cfg = FusionConfig()
    cloud = fuse(iter(frames), cfg)
    votes: dict[tuple, Counter] = {}
    for frame in frames:
        xyz, _, labels, _ = _backproject(frame, cfg)
        for key, label in zip(map(tuple, np.floor(xyz / cfg.voxel_size).astype(np.int64)),
                              labels.tolist()):
            votes.setdefault(key, Counter())[label] += 1
    keys = map(tuple, np.floor(cloud.xyz / cfg.voxel_size).astype(np.int64))
    want = [min(c, key=lambda label: (-c[label], label)) for c in (votes[k] for k in keys)]
    assert len(set(want)) > 5
    assert np.array_equal(cloud.semantic, np.array(want))


def test_region_growing_ties_go_to_the_lowest_index_as_before():
    """Hand-checked: two flat 5 x 5 patches 10 cm apart (not adjacent), a column of rough
    voxels between them 5 cm from each, all normals up: every rough voxel's two best
    neighbours tie (cos 1), and it joins the patch listed first, as the previous code did."""
    cfg = SuperpointConfig()
    grid = np.array([(x, y) for x in range(5) for y in range(5)], float) * 0.03
    right = np.c_[grid + [0.22, 0], np.zeros(25)]
    left = np.c_[grid, np.zeros(25)]
    rough = np.c_[np.full(5, 0.17), np.arange(5) * 0.03, np.zeros(5)]
    xyz = np.vstack([right, left, rough])            # the right patch has the lower indices
    normals = np.tile([0.0, 0.0, 1.0], (len(xyz), 1))
    curvature = np.r_[np.zeros(50), np.ones(5)]
    nbr = cKDTree(xyz).query(xyz, k=cfg.knn + 1)[1][:, 1:]
    adjacency = superpoints._adjacency(nbr, xyz, 3 * cfg.voxel_size)
    links = superpoints._Links.of(adjacency, xyz, normals)
    region = superpoints._region_growing(curvature, links, cfg)
    assert np.array_equal(region, _region_growing_ref(xyz, normals, curvature, adjacency, cfg))
    assert len(set(region[:25])) == 1 and len(set(region[25:50])) == 1 and region[0] != region[25]
    assert (region[50:] == region[0]).all()


def test_vccs_dots_are_einsums_bit_for_bit(cloud):
    """`_dots` (column by column) against the einsum VCCS used, on the cloud's voxel normals
    and random seeds and candidates."""
    rng = np.random.default_rng(0)
    normals = np.asarray(cloud.normals, dtype=np.float64)
    seeds = normals[rng.integers(0, len(normals), 500)]
    cand = rng.integers(0, len(seeds), (len(normals), 8))
    assert np.array_equal(superpoints._dots(normals, seeds, cand),
                          np.einsum("ij,ikj->ik", normals, seeds[cand]))
