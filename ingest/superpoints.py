"""Superpoints (paper appendix 2): VCCS-style supervoxels and curvature-based region growing over
one voxelised cloud, merged by the majority rule, plus the superpoint adjacency graph.

- VCCS branch: seeds on a grid of `seed_resolution`, then k-means-like local assignment of
  voxels to their nearest seeds under a distance mixing space, normal and colour (Papon et al.
  2013); each supervoxel is then split into its connected parts (VCCS grows by adjacency, so its
  segments are connected).
- Region-growing branch (PCL/GrowSP style): voxels below a curvature threshold join when their
  normals agree within `rg_angle_deg`; higher-curvature voxels attach to an agreeing smooth
  neighbour but never propagate a region (they are PCL's non-seed points).
- Majority rule: a supervoxel takes its dominant region label if that label covers more than
  half of its voxels, otherwise it keeps its own label.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from herodb.errors import InvalidArgument


@dataclass
class SuperpointConfig:
    voxel_size: float = 0.03          # metres; the cloud is voxelised to this before segmenting
    seed_resolution: float = 0.25     # metres; VCCS seed grid
    spatial_weight: float = 1.0       # VCCS distance weights (space / normal / colour)
    normal_weight: float = 2.0
    color_weight: float = 1.0
    vccs_iterations: int = 5
    knn: int = 12                     # neighbours for normals, curvature and voxel adjacency
    rg_angle_deg: float = 5.0         # region growing: max normal angle between neighbours
    rg_curvature: float = 0.04        # region growing: max curvature of a point that propagates
    rg_min_voxels: int = 20           # smaller regions are no region (their voxels stay VCCS)


@dataclass
class Superpoints:
    labels: np.ndarray        # (N,) superpoint id of every input point, 0..count-1
    count: int
    voxel_of_point: np.ndarray  # (N,) voxel index of every input point
    voxel_xyz: np.ndarray     # (V, 3) voxel centroids
    voxel_rgb: np.ndarray     # (V, 3) float mean colour in [0, 1]
    voxel_normals: np.ndarray  # (V, 3) unit normals, oriented (see `_orient`)
    voxel_labels: np.ndarray  # (V,) superpoint id of every voxel
    adjacency: sp.csr_matrix  # (V, V) symmetric 0/1 adjacency of voxels (KNN within 3 voxels)
    contacts: sp.csr_matrix   # (count, count) symmetric voxel-adjacency counts between superpoints

    def edges(self, order: int = 1, among: np.ndarray | None = None) -> np.ndarray:
        """(E, 2) superpoint pairs i < j within neighbourhood order `order` (1 = touching).
        With `among` ((count,) bool), only those superpoints and paths through them count: two
        things standing on the floor are not neighbours through the floor."""
        if order < 1:
            raise InvalidArgument("neighbourhood order must be >= 1", field="neighbourhood_order")
        step = (self.contacts > 0).astype(np.int32)
        if among is not None:
            keep = sp.diags(np.asarray(among, dtype=np.float64))
            step = (keep @ step @ keep).astype(np.int32).tocsr()
            step.eliminate_zeros()
        reach = step.copy()
        for _ in range(order - 1):
            reach = ((reach + reach @ step) > 0).astype(np.int32)
        upper = sp.triu(reach, k=1).tocoo()
        return np.stack([upper.row, upper.col], axis=1).astype(np.int64)


def compute_superpoints(xyz: np.ndarray, rgb: np.ndarray, config: SuperpointConfig,
                        normals: np.ndarray | None = None,
                        viewpoints: np.ndarray | None = None) -> Superpoints:
    """Superpoints of a cloud (`xyz` N x 3 metres, `rgb` N x 3 uint8; optional per-point
    `normals`; optional per-point `viewpoints` N x 3, a position the point was seen from, NaN
    where unknown, used to orient normals)."""
    xyz = np.asarray(xyz, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or len(xyz) == 0:
        raise InvalidArgument(f"expected a non-empty N x 3 array, got shape {xyz.shape}",
                              field="xyz")
    if rgb.shape != xyz.shape:
        raise InvalidArgument(f"rgb shape {rgb.shape} does not match xyz {xyz.shape}", field="rgb")
    vox, voxel_of_point = _voxelise(xyz, config.voxel_size)
    n_vox = len(vox)
    v_xyz = _mean_by(xyz, voxel_of_point, n_vox)
    v_rgb = _mean_by(rgb.astype(np.float64) / 255.0, voxel_of_point, n_vox)
    knn = min(config.knn, n_vox - 1)
    if knn < 3:
        raise InvalidArgument(f"too few voxels ({n_vox}) to segment", field="xyz")
    # workers=-1: the queries split over the cores; each point's answer is the same
    nbr = cKDTree(v_xyz).query(v_xyz, k=knn + 1, workers=-1)[1][:, 1:]
    v_norm, curvature = _normals_curvature(v_xyz, nbr)
    if normals is not None:   # trust given normals for direction, keep curvature from PCA
        # a normal's sign is arbitrary until `_orient`: align the voxel's points with its PCA
        # normal before averaging, or opposite ones cancel (dense clouds, many points a voxel)
        given = np.asarray(normals, dtype=np.float64)
        flip = np.einsum("ij,ij->i", given, v_norm[voxel_of_point]) < 0
        given = _mean_by(np.where(flip[:, None], -given, given), voxel_of_point, n_vox)
        ok = np.linalg.norm(given, axis=1) > 1e-6
        v_norm[ok] = given[ok] / np.linalg.norm(given[ok], axis=1, keepdims=True)
    v_view = None
    if viewpoints is not None:
        seen = np.isfinite(viewpoints).all(axis=1)
        v_view = np.full((n_vox, 3), np.nan)
        hit = np.bincount(voxel_of_point[seen], minlength=n_vox) > 0
        v_view[hit] = _mean_by(viewpoints[seen], voxel_of_point[seen], n_vox)[hit]
    v_norm = _orient(v_xyz, v_norm, v_view)
    adjacency = _adjacency(nbr, v_xyz, 3.0 * config.voxel_size)
    links = _Links.of(adjacency, v_xyz, v_norm)
    vccs = _vccs(v_xyz, v_rgb, v_norm, links, config)
    region = _region_growing(curvature, links, config)
    labels = _majority_merge(vccs, region)
    contacts = _contacts(labels, adjacency)
    return Superpoints(labels=labels[voxel_of_point], count=int(labels.max()) + 1,
                       voxel_of_point=voxel_of_point, voxel_xyz=v_xyz, voxel_rgb=v_rgb,
                       voxel_normals=v_norm, voxel_labels=labels, adjacency=adjacency,
                       contacts=contacts)


def _voxelise(xyz: np.ndarray, size: float) -> tuple[np.ndarray, np.ndarray]:
    return unique_rows(np.floor((xyz - xyz.min(axis=0)) / size).astype(np.int64))


def unique_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`np.unique(rows, axis=0, return_inverse=True)` of an N x d integer array (the inverse
    flat): the same lexicographic order through one int64 key per row (C-order index in the
    rows' bounding box) where that box fits, several times faster than unique over rows."""
    if len(rows):
        lo = rows.min(axis=0)
        span = rows.max(axis=0) - lo + 1
        if np.prod(span.astype(np.float64)) < 2.0 ** 62:
            keys, inverse = np.unique(np.ravel_multi_index(tuple((rows - lo).T), span),
                                      return_inverse=True)
            return np.stack(np.unravel_index(keys, span), axis=1) + lo, inverse.ravel()
    uniq, inverse = np.unique(rows, axis=0, return_inverse=True)
    return uniq, inverse.ravel()


def _mean_by(values: np.ndarray, index: np.ndarray, n: int) -> np.ndarray:
    # bincount adds in input order, as np.add.at did, at a fraction of its cost
    sums = np.stack([np.bincount(index, weights=values[:, j], minlength=n)
                     for j in range(values.shape[1])], axis=1)
    return sums / np.maximum(np.bincount(index, minlength=n), 1)[:, None]


def _normals_curvature(xyz: np.ndarray, nbr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normals (open3d KNN PCA) and surface variation l0 / (l0 + l1 + l2) from the same
    neighbourhoods' covariances."""
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    param = o3d.geometry.KDTreeSearchParamKNN(nbr.shape[1] + 1)
    pcd.estimate_covariances(param)
    pcd.estimate_normals(param)       # from those covariances: one neighbour search, same normals
    eig = np.linalg.eigvalsh(np.asarray(pcd.covariances))
    curvature = eig[:, 0] / np.maximum(eig.sum(axis=1), 1e-12)
    return np.asarray(pcd.normals).copy(), curvature


def _orient(xyz: np.ndarray, normals: np.ndarray, viewpoints: np.ndarray | None) -> np.ndarray:
    """Point normals towards the position each voxel was seen from (a mean of camera centres in
    front of a surface stays in front of it); where unknown, up for near-horizontal surfaces
    (indoor scans see those from above) and towards the cloud's vertical axis for the rest
    (surfaces of a room scan face its inside)."""
    centre = (xyz.min(axis=0) + xyz.max(axis=0)) / 2
    toward = np.where(np.abs(normals[:, 2:3]) > 0.7, [[0.0, 0.0, 1.0]],
                      np.c_[centre[:2] - xyz[:, :2], np.zeros(len(xyz))])
    if viewpoints is not None:
        known = np.isfinite(viewpoints).all(axis=1)
        toward[known] = viewpoints[known] - xyz[known]
    flip = np.einsum("ij,ij->i", normals, toward) < 0
    out = normals.copy()
    out[flip] *= -1
    return out


def _adjacency(nbr: np.ndarray, xyz: np.ndarray, max_dist: float) -> sp.csr_matrix:
    near = np.sqrt(_squared_distance(xyz, xyz, nbr)) <= max_dist    # (V, knn): np.linalg.norm
    rows = np.broadcast_to(np.arange(len(nbr))[:, None], nbr.shape)[near]
    cols = nbr[near]
    a = sp.coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)),
                      shape=(len(nbr), len(nbr))).tocsr()
    return ((a + a.T) > 0).astype(np.int8).tocsr()


def _vccs(xyz: np.ndarray, rgb: np.ndarray, normals: np.ndarray, links: _Links,
          cfg: SuperpointConfig) -> np.ndarray:
    """Supervoxel label per voxel."""
    cells = np.floor((xyz - xyz.min(axis=0)) / cfg.seed_resolution).astype(np.int64)
    cell = unique_rows(cells)[1]
    # seed of each cell: the voxel nearest its cell's centroid
    centroid = _mean_by(xyz, cell, cell.max() + 1)
    d = np.linalg.norm(xyz - centroid[cell], axis=1)
    order = np.lexsort((d, cell))
    seeds = order[np.r_[True, cell[order][1:] != cell[order][:-1]]]
    s_xyz, s_rgb, s_norm = xyz[seeds], rgb[seeds], normals[seeds]
    k = min(8, len(seeds))
    label = np.zeros(len(xyz), dtype=np.int64)
    for _ in range(cfg.vccs_iterations):
        cand = cKDTree(s_xyz).query(xyz, k=k, workers=-1)[1].reshape(len(xyz), k)
        dist = (cfg.spatial_weight * _squared_distance(xyz, s_xyz, cand) / cfg.seed_resolution ** 2
                + cfg.color_weight * _squared_distance(rgb, s_rgb, cand) / 0.1
                + cfg.normal_weight * (1 - np.abs(_dots(normals, s_norm, cand))))
        label = np.take_along_axis(cand, dist.argmin(axis=1)[:, None], axis=1)[:, 0]
        used = np.flatnonzero(np.bincount(label, minlength=len(s_xyz)))   # np.unique, no sort
        label = np.searchsorted(used, label)
        s_xyz = _mean_by(xyz, label, len(used))
        s_rgb = _mean_by(rgb, label, len(used))
        # sign-align normals to the seed's before averaging (normals are axes here)
        sign = np.sign(np.einsum("ij,ij->i", normals, s_norm[used][label]))[:, None]
        s_norm = _mean_by(normals * np.where(sign == 0, 1, sign), label, len(used))
        s_norm /= np.maximum(np.linalg.norm(s_norm, axis=1, keepdims=True), 1e-12)
        k = min(8, len(used))
    return _split_connected(label, links, _surface_links(links, cfg.voxel_size))


def _squared_distance(a: np.ndarray, b: np.ndarray, cand: np.ndarray) -> np.ndarray:
    """(N, k) squared distances of the rows of `a` (N x 3) to the rows `cand` (N x k) of `b`,
    summed x, y, z in that order (as np.sum over the axis), column by column: no N x k x 3
    temporaries."""
    out = np.zeros(cand.shape)
    for j in range(a.shape[1]):
        d = a[:, j:j + 1] - b[:, j][cand]
        out += d * d
    return out


def _dots(a: np.ndarray, b: np.ndarray, cand: np.ndarray) -> np.ndarray:
    """(N, k) dot products of the rows of `a` (N x 3) with the rows `cand` (N x k) of `b`, as
    `np.einsum("ij,ikj->ik", a, b[cand])` computes them (its order for three terms:
    (x + z) + y; tests/ingest/test_objects_equivalence.py checks it bit for bit), column by
    column: no N x k x 3 gather."""
    x, y, z = (a[:, j:j + 1] * b[:, j][cand] for j in range(3))
    return (x + z) + y


@dataclass
class _Links:
    """The voxel adjacency's pairs i < j (it is symmetric) and what the stages test on them,
    computed once: every quantity is the same, up to sign before `abs`, for (j, i)."""

    i: np.ndarray
    j: np.ndarray
    dist: np.ndarray          # |x_j - x_i|
    off_i: np.ndarray         # |n_i . (x_j - x_i)|: x_j's distance to i's tangent plane
    off_j: np.ndarray         # |n_j . (x_j - x_i)|
    cos: np.ndarray           # |n_i . n_j|

    @classmethod
    def of(cls, adjacency: sp.csr_matrix, xyz: np.ndarray, normals: np.ndarray) -> _Links:
        upper = sp.triu(adjacency, k=1).tocoo()
        i, j = upper.row.astype(np.int64), upper.col.astype(np.int64)
        d = xyz[j] - xyz[i]
        ni, nj = normals[i], normals[j]
        return cls(i, j, np.linalg.norm(d, axis=1), np.abs(np.einsum("ij,ij->i", ni, d)),
                   np.abs(np.einsum("ij,ij->i", nj, d)), np.abs(np.einsum("ij,ij->i", ni, nj)))


def _surface_links(links: _Links, voxel_size: float) -> np.ndarray:
    """Which voxel adjacency links run along a surface: touching voxels (26-neighbourhood), or
    farther ones (adjacency reaches 3 voxels, bridging sampling holes) on each other's tangent
    plane; parallel faces a few centimetres apart (a box's side beside a door jamb) stay apart."""
    touching = links.dist <= np.sqrt(3) * voxel_size
    return touching | ((links.off_i <= voxel_size) & (links.off_j <= voxel_size))


def _components(n: int, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Connected component label of each of `n` nodes under the undirected edges (i, j)."""
    g = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    return connected_components(g, directed=False)[1]


def _split_connected(label: np.ndarray, links: _Links, keep: np.ndarray) -> np.ndarray:
    same = keep & (label[links.i] == label[links.j])
    return _components(len(label), links.i[same], links.j[same])


def _region_growing(curvature: np.ndarray, links: _Links, cfg: SuperpointConfig) -> np.ndarray:
    """Region label per voxel, -1 where no region (too small). Order-free formulation of PCL's
    region growing: smooth voxels (curvature below threshold) form regions through agreeing
    neighbours; a rough voxel joins the region of its most agreeing smooth neighbour. Agreeing
    neighbours also lie on one another's tangent plane: adjacency reaches 3 voxels, so two
    parallel faces a few centimetres apart (a box's side and the door jamb beside it) would
    otherwise grow into one region. Voxel r agrees with its neighbour c when their normals
    agree and c lies on r's tangent plane (so r -> c and c -> r may differ)."""
    i, j = links.i, links.j
    parallel = links.cos >= np.cos(np.radians(cfg.rg_angle_deg))
    agree_ij = parallel & (links.off_i <= cfg.voxel_size / 2)      # i agrees with j
    agree_ji = parallel & (links.off_j <= cfg.voxel_size / 2)
    smooth = curvature <= cfg.rg_curvature
    both = (agree_ij | agree_ji) & smooth[i] & smooth[j]
    region = _components(len(curvature), i[both], j[both])
    region[~smooth] = -1
    # rough voxels: take the region of the best-agreeing smooth neighbour (ties: the lowest index)
    fwd = agree_ij & ~smooth[i] & smooth[j]
    bwd = agree_ji & ~smooth[j] & smooth[i]
    if fwd.any() or bwd.any():
        r, c = np.r_[i[fwd], j[bwd]], np.r_[j[fwd], i[bwd]]
        w = np.r_[links.cos[fwd], links.cos[bwd]]
        best = np.lexsort((c, -w, r))
        first = best[np.r_[True, r[best][1:] != r[best][:-1]]]
        region[r[first]] = region[c[first]]
    sizes = np.bincount(region[region >= 0], minlength=region.max() + 1)
    small = (region >= 0) & (sizes[np.maximum(region, 0)] < cfg.rg_min_voxels)
    region[small] = -1
    return region


def _majority_merge(vccs: np.ndarray, region: np.ndarray) -> np.ndarray:
    """A supervoxel takes its dominant region label if it covers > half its voxels."""
    n_sv = vccs.max() + 1
    valid = region >= 0
    pair = sp.coo_matrix((np.ones(valid.sum()), (vccs[valid], region[valid])),
                         shape=(n_sv, max(region.max() + 1, 1))).tocsr()
    size = np.bincount(vccs, minlength=n_sv)
    dominant = np.asarray(pair.argmax(axis=1)).ravel()
    cover = np.asarray(pair.max(axis=1).todense()).ravel()
    takes = cover > size / 2
    # region labels first, then supervoxels that keep their own label
    merged = np.where(takes, dominant, region.max() + 1 + np.arange(n_sv))
    return np.unique(merged[vccs], return_inverse=True)[1].ravel()


def _contacts(labels: np.ndarray, adjacency: sp.csr_matrix) -> sp.csr_matrix:
    a = adjacency.tocoo()
    n = labels.max() + 1
    cross = labels[a.row] != labels[a.col]
    return sp.coo_matrix((np.ones(cross.sum()), (labels[a.row][cross], labels[a.col][cross])),
                         shape=(n, n)).tocsr()
