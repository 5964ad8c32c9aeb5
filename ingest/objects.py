"""Objects: the Topological Clustering Strategy (paper, method and appendix 2).

superpoints -> superpoint graph to order r -> edge affinities -> progressive merging
(thresholds 0.9 -> 0.5 over 5 stages) -> object nodes (box, centroid, points, best views with
multi-scale crops, optional image embedding, oracle label by point majority).

Affinities: with views (posed RGB-D sources), the paper's joint-visibility-weighted cosine of two
superpoints' distributions over each co-visible view's 2D instance masks; without views
(point-cloud sources), a geometric affinity from normal angle, convexity and colour distance over
the superpoints' touching voxels. With the weights-free masks (faces of one object often get
different masks) the view affinity is max'ed with the geometric one (`geometric_support`).
`stats["affinity"]` records which was used.

Floor, walls and ceiling are removed before merging by geometry alone (planar horizontal
superpoints at a height level covering much of the footprint; tall planar vertical ones reaching
the top of the scan; high planes with nothing above; the reveals of openings, door jambs and
lintel soffits, lying between a wall's two faces), never by labels, and the superpoint graph is
built among the rest only: two things standing on the floor, or in one doorway, are not
neighbours through it. Source labels (oracle setting) only name the built objects.

Pipeline note: `ObjectConfig` is flat (scalars only, superpoint parameters inherited from
`SuperpointConfig`) so that it can be nested as `IngestConfig.objects` in `ingest/config.py` and
set with `objects.param=value`; its field names include all of `config.ObjectsConfig`'s.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Protocol

import numpy as np
import scipy.sparse as sp
from scipy import ndimage
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import eigsh
from scipy.spatial import ConvexHull, Delaunay, cKDTree

from ingest.masks import GraphMaskProvider, MaskProvider
from ingest.superpoints import SuperpointConfig, Superpoints, compute_superpoints, unique_rows

if TYPE_CHECKING:
    from ingest.fusion import FusedCloud, View


@dataclass
class ObjectConfig(SuperpointConfig):
    neighbourhood_order: int = 2      # superpoint graph edges up to this order r
    merge_start: float = 0.9          # progressive merging threshold, first stage (paper)
    merge_end: float = 0.5            # ... last stage (paper)
    merge_stages: int = 5             # (paper)
    mask_views: int = 40              # at most this many views (evenly spread) give masks
    min_visible_points: int = 5       # a view sees a superpoint with at least this many points
    weighted_mean: bool = True        # view affinity: sum(w cos) / sum(w); False: the paper's
                                      # literal 1/m sum(w cos) (see ViewAffinity)
    geometric_support: bool = True    # view affinity: max(view, geometric), so faces of one
                                      # object split by weights-free masks still join
    min_view_contacts: int = 10       # view affinity: scaled by voxel contacts / this (capped
                                      # at 1): regions that barely touch are not joined by masks
    normal_sigma_deg: float = 25.0    # geometric affinity: concave-angle falloff
    color_sigma: float = 0.3          # geometric affinity: RGB distance falloff (RGB in [0, 1])
    color_waive_contact: float = 0.5  # colour term waived at this contact share or more (of the
                                      # smaller region's contacts; 0: never) ...
    color_waive_shape: float = 0.7    # ... and this shape score or more
    weak_contact_share: float = 0.1   # regions of min_points or more touching along less than
                                      # this contact share: affinity x share / this (0: never)
    neck_split: bool = True           # built objects cut where parts meet along less than that
                                      # share (`split_necks`)
    plane_thickness: float = 0.03     # metres (PCA std) under which a superpoint is planar
    level_coverage: float = 0.25      # horizontal planes at one height covering this share of
                                      # the footprint are floor or ceiling
    wall_min_height: float = 1.5      # metres; taller planar vertical superpoints are walls
    wall_min_length: float = 1.0      # metres of horizontal extent for a wall
    wall_top_gap: float = 0.25        # metres; a wall's top is this close to the scan's top nearby
    wall_max_thickness: float = 0.5   # metres between a wall's two faces (door jambs, lintels)
    wall_max_gap: float = 1.5         # metres of opening between a wall and a wall piece in its plane
    ceiling_min_height: float = 2.1   # metres over the floor of ceilings and upper storeys
    min_points: int = 100             # smaller segments join a touching object or are dropped
                                      # (ScanNet benchmark's minimum instance size), unless:
    compact_min_points: int = 10      # a segment of this many points or more, touching no other
    compact_min_height: float = 0.1   # object, this many metres tall and wide and mostly away
                                      # from structure (a ball seen by few points in a doorway)
                                      # is an object too (`compact_segments`)
    sliver_cell: float = 0.1          # metres; top-down cells of an object's height profile
    sliver_rise: float = 0.4          # metres; cells rising this far above the object's typical
    sliver_share: float = 0.1         # top, on at most this share of its cells, are structure
                                      # it touched (a door jamb beside a carton): cut off
    lintel_gap: float = 0.3           # metres; an empty height band this tall inside an object
    support_min_area: float = 0.15    # m^2; a horizontal plane this large in an object supports
    support_max_share: float = 0.6    # things on it: parts wholly above it, resting inside its
    support_inside: float = 0.5       # footprint (this share of their points), no wider than this
                                      # share of it and not a vertical plane, become objects
    lintel_height: float = 1.6        # with everything above it this high over the object's
                                      # bottom: the upper part is structure (a lintel over a screen)
    views_per_object: int = 10        # views kept (and encoded) per object (paper)
    crop_scales: int = 5              # global context: scale steps (paper)
    crop_scale_ratio: float = 0.1     # ... growth per step (paper)
    oracle_labels: bool = True        # attach source labels to built objects by point majority


class Embedder(Protocol):
    has_image_tower: bool

    def embed_images(self, images: list[np.ndarray]) -> np.ndarray: ...


@dataclass
class ObjectView:
    view_index: int                   # View.index
    n_visible: int                    # object points visible in this view
    crops: list[tuple[int, int, int, int]]  # (u0, v0, u1, v1) pixel boxes, growing scales


@dataclass(eq=False)               # identity: fields are arrays
class ObjectSegment:
    points_idx: np.ndarray            # indices into the cloud's points
    centroid: np.ndarray
    bbox_min: np.ndarray              # axis-aligned, source coordinates
    bbox_max: np.ndarray
    n_points: int
    color: np.ndarray                 # mean RGB, uint8
    label: str | None
    caption: str | None
    embedding: np.ndarray | None
    views: list[ObjectView]
    score: float = 1.0                # confidence: mean affinity of the merges that formed it
                                      # x n / (n + min_points) x `_normal_spread` x
                                      # (1 - `_contact_share`): small, flat and touching
                                      # segments are more often fragments (instance AP ranks
                                      # by it)


@dataclass
class ObjectResult:
    objects: list[ObjectSegment]
    labels: np.ndarray                # (N,) object index per cloud point, -1 = none
    stats: dict[str, Any] = field(default_factory=dict)


Progress = Callable[[str, float], None]   # (step name, fraction done in [0, 1])


def build_objects(cloud: FusedCloud, config: ObjectConfig | None = None, *,
                  mask_provider: MaskProvider | None = None, embedder: Embedder | None = None,
                  progress: Progress | None = None) -> ObjectResult:
    """Object nodes of a fused cloud. Clouds with views get the paper's mask affinities (masks
    from `mask_provider`, default `GraphMaskProvider`); others get geometric ones. `embedder`
    (optional, with an image tower) embeds each object's crops. `progress(step, fraction)`."""
    cfg = _as_config(config)
    report = progress or (lambda step, fraction: None)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    sps = compute_superpoints(cloud.xyz, cloud.rgb, cfg, normals=cloud.normals,
                              viewpoints=_seen_from(cloud))
    timings["superpoints"] = time.perf_counter() - t0
    report("superpoints", 1.0)

    t0 = time.perf_counter()
    structure = structural_superpoints(sps, cfg)
    keep = ~structure
    edges = sps.edges(cfg.neighbourhood_order, among=keep)
    geo = GeometricAffinity(sps, cfg)
    provider = None
    if cloud.views:
        provider = mask_provider or GraphMaskProvider()
        affinity = ViewAffinity(sps, cloud, provider, cfg, geo, report)
        mode = f"views ({provider.name} masks, joint-visibility cosine" + (
            ", max with geometry)" if cfg.geometric_support else ")")
    else:
        affinity = geo
        mode = "geometry (normal angle, convexity, colour)"
    timings["affinity"] = time.perf_counter() - t0
    report("affinity", 1.0)

    t0 = time.perf_counter()
    region, score, merges = progressive_merge(sps.count, edges, affinity, cfg, report)
    region[structure] = -1
    region = absorb_small(region, sps, cfg.min_points)
    region, score = split_supported(sps, region, score, cfg)
    region, score = split_necks(sps, region, score, geo, cfg)
    timings["merging"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    point_region = region[sps.labels]
    sizes = np.bincount(point_region[point_region >= 0], minlength=max(region.max() + 1, 1))
    compact = compact_segments(sps, region, structure, sizes, cfg)
    kept = np.flatnonzero((sizes >= cfg.min_points) | compact)
    remap = np.full(len(sizes) + 1, -1)
    remap[kept] = np.arange(len(kept))
    before = remap[point_region]          # -1 stays -1 through remap[-1]
    labels = detach_structure(cloud.xyz, before, cfg, keep=compact[kept])
    # detaching may drop objects (renumbering the rest): each survivor's region before it
    region_of = np.zeros(labels.max() + 1, np.int64)
    region_of[labels[labels >= 0]] = kept[before[labels >= 0]]
    objects = [_object(cloud, np.flatnonzero(labels == k), float(score[r]), cfg)
               for k, r in enumerate(region_of)]
    normals = cloud.normals if cloud.normals is not None else \
        sps.voxel_normals[sps.voxel_of_point]
    apart = np.maximum(1.0 - _contact_share(cloud.xyz, labels, len(objects), 2 * cfg.voxel_size),
                       0.01)                          # > 0: wholly touching ones still rank
    for k, ob in enumerate(objects):    # confidence: merge affinity, discounted for small,
        # flat and touching segments (fragments)
        ob.score *= ob.n_points / (ob.n_points + cfg.min_points) * \
            _normal_spread(normals[ob.points_idx]) * float(apart[k])
    _attach_views(objects, labels, cloud, cfg)
    if embedder is not None and getattr(embedder, "has_image_tower", False):
        _embed(objects, cloud, embedder)
    timings["nodes"] = time.perf_counter() - t0
    report("objects", 1.0)

    stats = {
        "affinity": mode,
        "mask_provider": provider.name if provider else None,
        "superpoints": sps.count,
        "structure_superpoints": int(structure.sum()),
        "structure_points": int(structure[sps.labels].sum()),
        "graph_edges": int(len(edges)),
        "merges_per_stage": merges,
        "objects": len(objects),
        "oracle_labels": bool(cfg.oracle_labels and cloud.semantic is not None),
        "embedded": bool(objects and objects[0].embedding is not None),
        "timings_s": timings,
    }
    return ObjectResult(objects=objects, labels=labels, stats=stats)


def _normal_spread(normals: np.ndarray) -> float:
    """sqrt(1.5 (1 - l)), l the largest eigenvalue of the mean n n^T of unit `normals` (sign
    free): 0 for one plane, 1 for normals spread evenly over all directions. Without views a
    single face is more often a fragment (a face of a box, a piece of wall or table top) than
    a whole object, so it is less confident."""
    n = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    top = np.linalg.eigvalsh(n.T @ n / max(len(n), 1))[-1]
    return float(np.sqrt(np.clip(1.5 * (1.0 - top), 1e-4, 1.0)))    # > 0: flat ones still rank


def _contact_share(xyz: np.ndarray, labels: np.ndarray, n_objects: int, radius: float
                   ) -> np.ndarray:
    """Per object, the share of its points within `radius` of another object's point
    (structure and unassigned points do not count): a fragment (a face of a box, a table top
    cut from its legs) touches its sibling along a whole edge."""
    owned = np.flatnonzero(labels >= 0)
    if not len(owned):
        return np.zeros(n_objects)
    own = labels[owned]
    dist, near = cKDTree(xyz[owned]).query(xyz[owned], k=8, distance_upper_bound=radius)
    found = np.isfinite(dist)
    touches = (found & (own[np.where(found, near, 0)] != own[:, None])).any(axis=1)
    return np.bincount(own, weights=touches, minlength=n_objects) / \
        np.maximum(np.bincount(own, minlength=n_objects), 1)


def _seen_from(cloud: FusedCloud) -> np.ndarray | None:
    """Per point, the centre of a camera that sees it (NaN where none does), to orient normals;
    without views, the nearest camera centre; None without cameras."""
    if cloud.views:
        out = np.full((len(cloud.xyz), 3), np.nan)
        for view in cloud.views:
            out[view.point_idx] = view.pose[:3, 3]
        return out
    cams = np.asarray(cloud.camera_positions, dtype=np.float64).reshape(-1, 3)
    if not len(cams):
        return None
    return cams[cKDTree(cams).query(cloud.xyz)[1]]


def _as_config(config: Any) -> ObjectConfig:
    """An ObjectConfig from `config`, which may be any object carrying some of its fields
    (e.g. an older stage config); missing fields take the defaults."""
    if config is None or isinstance(config, ObjectConfig):
        return config or ObjectConfig()
    names = {f.name for f in dataclasses.fields(ObjectConfig)}
    return ObjectConfig(**{k: v for k, v in vars(config).items() if k in names})


# --- structure (floor, walls, ceiling) ------------------------------------------------------


def structural_superpoints(sps: Superpoints, cfg: ObjectConfig) -> np.ndarray:
    """(count,) True for superpoints that are floor, ceiling or wall, judged by plane fitting
    and extent, never by labels: planar horizontal ones at a height level whose planes cover
    `level_coverage` of the cloud's BEV footprint (counted in BEV cells, so sparse sampling of
    flat areas does not matter), and planar vertical ones taller than `wall_min_height`, longer
    than `wall_min_length`, whose top reaches the top of the scan around them (`wall_top_gap`;
    a wardrobe front has the wall rising behind it), and, for partly scanned ceilings, planar
    near-horizontal ones with nothing above them `ceiling_min_height` over the floor. Planar
    neighbours of these in the same plane and colour, or tall, vertical and reaching the top,
    join them (wall pieces beside doors and at wall ends)."""
    xyz, lab = sps.voxel_xyz, sps.voxel_labels
    n = sps.count
    cnt = np.bincount(lab, minlength=n)
    mean, normal, thickness, lo, hi = _superpoint_shape(sps)
    planar = (thickness < cfg.plane_thickness) & (cnt >= 20)
    extent = hi - lo

    bev = np.floor(xyz[:, :2] / 0.2).astype(np.int64)     # coarse: flat areas are sampled sparsely
    bev_id = unique_rows(bev)[1]
    horizontal = planar & (np.abs(normal[:, 2]) > 0.9)
    level = np.zeros(n, dtype=bool)
    for i in np.flatnonzero(horizontal):
        same = horizontal & (np.abs(mean[:, 2] - mean[i, 2]) < 0.1)
        covered = len(np.unique(bev_id[same[lab]]))
        level[i] = covered >= cfg.level_coverage * (bev_id.max() + 1)
    # a level is the floor (the lowest, at the bottom of the scan) or a storey height above it:
    # a big table top in a partial scan covers much of the footprint too
    bottom = np.percentile(xyz[:, 2], 1)
    floors = level & (mean[:, 2] <= bottom + 0.3)
    floor_z = mean[floors, 2].min() if floors.any() else bottom
    level &= (mean[:, 2] <= floor_z + 0.15) | (mean[:, 2] >= floor_z + cfg.ceiling_min_height)

    vertical = planar & (np.abs(normal[:, 2]) < 0.15)
    tall = vertical & (extent[:, 2] >= cfg.wall_min_height) & \
        (np.hypot(extent[:, 0], extent[:, 1]) >= cfg.wall_min_length)
    # a wall reaches the top of the scan around it; a wardrobe front has the wall rising behind
    cells = np.floor((xyz[:, :2] - xyz[:, :2].min(axis=0)) / 0.1).astype(np.int64)
    top = np.full(cells.max(axis=0) + 1, -np.inf)
    np.maximum.at(top, (cells[:, 0], cells[:, 1]), xyz[:, 2])
    local_top = ndimage.maximum_filter(top, size=7)[cells[:, 0], cells[:, 1]]
    reach = np.full(n, -np.inf)
    np.maximum.at(reach, lab, local_top)
    # or the upper part of a wall above furniture: seen only above it, but reaching the scan's
    # top at ceiling height, where no furniture face is long, planar and level with the ceiling
    upper = vertical & (hi[:, 2] >= floor_z + cfg.ceiling_min_height) & \
        (np.hypot(extent[:, 0], extent[:, 1]) >= cfg.wall_min_length)
    wall = (tall | upper) & (hi[:, 2] >= reach - cfg.wall_top_gap)
    # partly scanned ceilings: horizontal-ish planes with nothing above, high over the floor
    ceiling = planar & (np.abs(normal[:, 2]) > 0.8) & (hi[:, 2] >= reach - cfg.wall_top_gap) & \
        (mean[:, 2] >= floor_z + cfg.ceiling_min_height)
    structure = level | wall | ceiling
    # pieces that region growing cut off a structural plane (beside doors, at wall ends): the
    # same plane and colour as a structural neighbour, or tall and vertical, reaching the top;
    # and the reveals of openings (door jambs, lintel soffits), which lie between a wall's faces
    rgb = _mean_rows(sps.voxel_rgb, lab, n)
    top_tall = vertical & (extent[:, 2] >= cfg.wall_min_height) & (hi[:, 2] >= reach - cfg.wall_top_gap)
    tall_enough = vertical & (extent[:, 2] >= cfg.wall_min_height)
    c = sps.contacts.tocoo()
    for _ in range(3):
        i, j = c.row, c.col
        grow = structure[i] & ~structure[j] & planar[j]
        i, j = i[grow], j[grow]
        coplanar = (np.abs(np.einsum("ij,ij->i", normal[i], normal[j])) > np.cos(np.radians(10)))
        coplanar &= np.abs(np.einsum("ij,ij->i", mean[j] - mean[i], normal[i])) < 0.05
        coplanar &= np.linalg.norm(rgb[j] - rgb[i], axis=1) < 0.1
        joins = np.r_[j[coplanar | top_tall[j]],
                      np.flatnonzero(_reveals(sps, structure & vertical, mean, normal, cfg)),
                      np.flatnonzero(_in_wall_plane(structure & tall_enough, ~structure &
                                                    tall_enough, mean, normal, lo, hi, cfg))]
        if not len(joins):
            break
        structure[joins] = True
    return structure


def _in_wall_plane(walls: np.ndarray, candidates: np.ndarray, mean: np.ndarray,
                   normal: np.ndarray, lo: np.ndarray, hi: np.ndarray, cfg: ObjectConfig
                   ) -> np.ndarray:
    """(count,) True for `candidates` lying in the plane of one of the `walls` (normals within
    10 degrees, 5 cm off it) with at most `wall_max_gap` between their extents along it: the
    wall piece beside a door, cut off from the rest of its wall by the opening and seen only
    in part (too short, its top occluded). Furniture stands in front of a wall, not in it."""
    out = np.zeros(len(mean), dtype=bool)
    w, c = np.flatnonzero(walls), np.flatnonzero(candidates)
    if not len(w) or not len(c):
        return out
    parallel = np.abs(normal[c] @ normal[w].T) > np.cos(np.radians(10))
    offset = np.abs(np.einsum("cwk,wk->cw", mean[c][:, None, :] - mean[w][None, :, :], normal[w]))
    # gap between the two horizontal extents (box to box, in the floor plane)
    gap = np.maximum(lo[c][:, None, :2] - hi[w][None, :, :2], lo[w][None, :, :2] - hi[c][:, None, :2])
    gap = np.linalg.norm(np.maximum(gap, 0), axis=2)
    out[c] = (parallel & (offset < 0.05) & (gap <= cfg.wall_max_gap)).any(axis=1)
    return out


def _reveals(sps: Superpoints, faces: np.ndarray, mean: np.ndarray, normal: np.ndarray,
             cfg: ObjectConfig) -> np.ndarray:
    """(count,) True for non-face superpoints that touch two parallel wall `faces` at most
    `wall_max_thickness` apart and lie between them: door jambs and lintel soffits span a
    wall's thickness, while an obstacle standing in the doorway sticks out of it. Unsigned
    plane normals: normals of voxels no kept view saw are oriented by guesswork."""
    lab, xyz = sps.voxel_labels, sps.voxel_xyz
    n = sps.count
    c = sps.contacts.tocsr()
    by_sp = np.split(np.argsort(lab, kind="stable"), np.cumsum(np.bincount(lab, minlength=n))[:-1])
    out = np.zeros(n, dtype=bool)
    for j in np.flatnonzero(~faces):
        near = c.indices[c.indptr[j]:c.indptr[j + 1]]
        near = near[faces[near]]
        a, b = np.triu_indices(len(near), k=1)
        a, b = near[a], near[b]
        cos = np.einsum("ij,ij->i", normal[a], normal[b])
        gap = np.einsum("ij,ij->i", normal[a], mean[b] - mean[a])
        pair = (np.abs(cos) > np.cos(np.radians(10))) & (np.abs(gap) > cfg.voxel_size) & \
            (np.abs(gap) <= cfg.wall_max_thickness)
        p = xyz[by_sp[j]]
        for fa, g in zip(a[pair], gap[pair]):
            t = (p - mean[fa]) @ normal[fa] * np.sign(g)     # 0 at face a, |g| at face b
            if np.mean((t >= -cfg.voxel_size) & (t <= abs(g) + cfg.voxel_size)) >= 0.9:
                out[j] = True
                break
    return out


# --- affinities ----------------------------------------------------------------------------


class GeometricAffinity:
    """Affinity of touching superpoints from their boundary voxels: each touching voxel pair
    scores 1 when the junction is convex or flat (normals within 10 degrees) and falls off with
    the normal angle when concave (LCCP's criterion: objects meet their support at concave
    edges); the pair score is multiplied by a colour term on the superpoints' mean colours.
    Merged regions average their members' touching pairs (average linkage).

    Contact share: c_ij / T_s, the pair's voxel contacts over all contacts of the smaller
    region s (fewer voxels) with any other region, structure included. The colour term is
    waived where the share is `color_waive_contact` or more at a shape score of
    `color_waive_shape` or more: pieces of one object touch along most of their boundary with
    a good shape score, and shading or a throw changes their colour (a sofa in eleven pieces on
    ScanNet). Two regions of `min_points` or more whose share is under `weak_contact_share` are
    scaled by share / that: things standing side by side touch along a small part of their
    boundary (a table and a sofa), and a good local score there is not enough to join them.
    Both rules were registered before being measured (docs/evaluation.md, section 2b)."""

    def __init__(self, sps: Superpoints, cfg: ObjectConfig) -> None:
        n = sps.count
        a = sp.triu(sps.adjacency, k=1).tocoo()
        lab = sps.voxel_labels
        cross = lab[a.row] != lab[a.col]
        u, v = a.row[cross], a.col[cross]
        nu, nv = sps.voxel_normals[u], sps.voxel_normals[v]
        cos = np.clip(np.einsum("ij,ij->i", nu, nv), -1, 1)
        angle = np.degrees(np.arccos(cos))
        convex = np.einsum("ij,ij->i", nu - nv, sps.voxel_xyz[u] - sps.voxel_xyz[v]) > 0
        pair = np.where(convex | (angle < 10), 1.0, np.exp(-(angle / cfg.normal_sigma_deg) ** 2))
        li, lj = np.minimum(lab[u], lab[v]), np.maximum(lab[u], lab[v])
        self._score = sp.coo_matrix((pair, (li, lj)), shape=(n, n)).tocsr()
        self._count = sp.coo_matrix((np.ones(len(pair)), (li, lj)), shape=(n, n)).tocsr()
        self._rgb = _mean_rows(sps.voxel_rgb, lab, n)
        self._size = np.bincount(lab, minlength=n).astype(np.float64)
        self._points = np.bincount(sps.labels, minlength=n).astype(np.float64)
        self._sigma = cfg.color_sigma
        self._waive, self._waive_shape = cfg.color_waive_contact, cfg.color_waive_shape
        self._weak, self._min_points = cfg.weak_contact_share, cfg.min_points

    def __call__(self, edges: np.ndarray, member: sp.csr_matrix, plain: bool = False
                 ) -> np.ndarray:
        """Affinity of region pairs `edges` (E x 2); `member` is regions x superpoints.
        `plain`: shape score times colour factor only (no waiver, no damping)."""
        score = member @ (self._score + self._score.T) @ member.T
        count = member @ (self._count + self._count.T) @ member.T
        s = np.asarray(score[edges[:, 0], edges[:, 1]]).ravel()
        c = np.asarray(count[edges[:, 0], edges[:, 1]]).ravel()
        weight = member @ self._size
        rgb = (member @ (self._rgb * self._size[:, None])) / np.maximum(weight, 1)[:, None]
        dc = np.linalg.norm(rgb[edges[:, 0]] - rgb[edges[:, 1]], axis=1)
        shape = np.where(c > 0, s / np.maximum(c, 1), 0.0)
        colour = np.exp(-(dc / self._sigma) ** 2)
        if plain:
            return shape * colour
        i, j = edges[:, 0], edges[:, 1]
        total = np.asarray(count.sum(axis=1)).ravel() - count.diagonal()
        share = c / np.maximum(total[np.where(weight[i] <= weight[j], i, j)], 1)
        if self._waive > 0:
            colour = np.where((share >= self._waive) & (shape >= self._waive_shape), 1.0, colour)
        out = shape * colour
        if self._weak > 0:
            pts = member @ self._points
            big = (pts[i] >= self._min_points) & (pts[j] >= self._min_points)
            out = np.where(big, out * np.minimum(share / self._weak, 1.0), out)
        return out


class ViewAffinity:
    """The paper's affinity: for regions i, j and the m views that see both,
    C = 1/m sum_k w_k cos(x_i^k, x_j^k), x^k the region's point counts over view k's mask ids,
    w_k = (|S_i^k|vis / |S_i^k|) (|S_j^k|vis / |S_j^k|) with |S^k| the region's points inside
    view k's frustum and |S^k|vis those the view sees (fusion's depth test). Pairs no view sees
    together fall back to the geometric affinity.

    By default the sum is normalised by sum_k w_k instead of m (a visibility-weighted mean of
    cosines, as in SAI3D): with 1/m, grazing views (w near 0) drag every pair below the paper's
    own first threshold of 0.9 unless both regions are fully visible in every view that sees
    them (measured on rendered boxes: faces of one box scored 0.07-0.4)."""

    def __init__(self, sps: Superpoints, cloud: FusedCloud, provider: MaskProvider,
                 cfg: ObjectConfig, fallback: GeometricAffinity, report: Progress) -> None:
        self._fallback = fallback
        self._min_vis = cfg.min_visible_points
        self._weighted = cfg.weighted_mean
        self._support = cfg.geometric_support
        self._contacts = sps.contacts
        self._min_contacts = cfg.min_view_contacts
        self._views = []   # per view: (masks counts sp x ids, visible sp, in-frustum sp)
        n = sps.count
        views = cloud.views
        if len(views) > cfg.mask_views:    # evenly spread subset: masks are the costly part
            views = [views[i] for i in np.linspace(0, len(views) - 1, cfg.mask_views).round()
                     .astype(int)]
        for k, view in enumerate(views):
            report("masks", (k + 1) / len(views))
            if not len(view.point_idx):
                continue
            ids = provider.masks(view.color, view.depth).ravel()[view.pixel]
            s = sps.labels[view.point_idx]
            on = ids > 0
            counts = sp.coo_matrix((np.ones(on.sum()), (s[on], ids[on])),
                                   shape=(n, int(ids.max()) + 1)).tocsr()
            visible = np.bincount(s, minlength=n).astype(np.float64)
            total = np.maximum(np.bincount(sps.labels[_in_frustum(cloud.xyz, view)],
                                           minlength=n), visible)
            self._views.append((counts, visible, total))

    def __call__(self, edges: np.ndarray, member: sp.csr_matrix) -> np.ndarray:
        total_c = np.zeros(len(edges))
        m = np.zeros(len(edges))
        i, j = edges[:, 0], edges[:, 1]
        for counts, visible, total in self._views:
            x = (member @ counts).tocsr()
            vis, tot = member @ visible, member @ total
            seen = (vis[i] >= self._min_vis) & (vis[j] >= self._min_vis)
            if not seen.any():
                continue
            e = np.flatnonzero(seen)
            dot = np.asarray(x[i[e]].multiply(x[j[e]]).sum(axis=1)).ravel()
            norm = np.sqrt(np.asarray(x.multiply(x).sum(axis=1)).ravel())
            cos = dot / np.maximum(norm[i[e]] * norm[j[e]], 1e-12)
            w = (vis[i[e]] / tot[i[e]]) * (vis[j[e]] / tot[j[e]])
            total_c[e] += w * cos
            m[e] += w if self._weighted else 1
        out = np.where(m > 0, total_c / np.maximum(m, 1e-12), 0.0)
        # masks alone do not join regions that barely touch in 3-D (a shelf whose corner meets
        # a sofa's seat: one mask in the image, a handful of voxel contacts in space)
        touch = np.asarray((member @ self._contacts @ member.T)[i, j]).ravel()
        out *= np.minimum(touch / max(self._min_contacts, 1), 1.0)
        unseen = m == 0
        if self._support:
            return np.maximum(out, self._fallback(edges, member))
        if unseen.any():
            out[unseen] = self._fallback(edges[unseen], member)
        return out


def _in_frustum(xyz: np.ndarray, view: View) -> np.ndarray:
    """Indices of points projecting inside the view's image, in front of the camera."""
    world_to_cam = np.linalg.inv(view.pose)
    # einsum, not @: BLAS threads make a (N, 3) x (3, 3) product 10x slower on a busy machine
    cam = np.einsum("ij,kj->ik", xyz, world_to_cam[:3, :3]) + world_to_cam[:3, 3]
    z = cam[:, 2]
    front = z > 1e-3
    uv = cam[front, :2] / z[front, None] * np.diag(view.intrinsics)[:2] + view.intrinsics[:2, 2]
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < view.width) & (uv[:, 1] >= 0) & (uv[:, 1] < view.height)
    return np.flatnonzero(front)[inside]


def _mean_rows(values: np.ndarray, index: np.ndarray, n: int) -> np.ndarray:
    sums = np.zeros((n, values.shape[1]))
    np.add.at(sums, index, values)
    return sums / np.maximum(np.bincount(index, minlength=n), 1)[:, None]


# --- merging -------------------------------------------------------------------------------


def progressive_merge(n: int, edges: np.ndarray, affinity: Callable[[np.ndarray, sp.csr_matrix],
                      np.ndarray], cfg: ObjectConfig, report: Progress | None = None
                      ) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Region of each of `n` superpoints after merging graph `edges` (E x 2) in stages with
    thresholds linearly relaxed from `merge_start` to `merge_end`. Within a stage, every region
    pair at or above the threshold is joined, affinities are recomputed on the merged regions,
    and this repeats until no pair qualifies. Returns (region per superpoint, score per region:
    mean affinity of the joins that formed it, 1 for untouched superpoints; joins per stage)."""
    region = np.arange(n)
    join_sum, join_n = np.zeros(n), np.zeros(n)     # per region
    merges = []
    thresholds = np.linspace(cfg.merge_start, cfg.merge_end, cfg.merge_stages)
    for stage, th in enumerate(thresholds):
        joined = 0
        while True:
            r_edges = _unique_pairs(region[edges], len(join_sum))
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
        if report:
            report("merging", (stage + 1) / len(thresholds))
    score = np.where(join_n > 0, join_sum / np.maximum(join_n, 1), 1.0)
    return region, score, merges


def _unique_pairs(pairs: np.ndarray, n: int) -> np.ndarray:
    """The distinct unordered pairs (E x 2, values < n) as rows (min, max) in lexicographic
    order, self-pairs dropped: `np.unique(np.sort(pairs, axis=1), axis=0)` through one int64
    key per pair (10x faster than unique over rows)."""
    lo, hi = pairs.min(axis=1), pairs.max(axis=1)
    keys = np.unique(lo[lo != hi] * np.int64(n) + hi[lo != hi])
    return np.stack([keys // n, keys % n], axis=1)


def absorb_small(region: np.ndarray, sps: Superpoints, min_points: int) -> np.ndarray:
    """Regions under `min_points` points join the touching region (not structure, -1) they share
    most voxel contacts with, if it is large enough itself; the rest stay small (and are then
    dropped). Fragments of an object (a handle, a badly lit corner) thus stay with it."""
    n_reg = region.max() + 1
    ok = region >= 0
    size = np.bincount(region[sps.labels][ok[sps.labels]], minlength=n_reg)
    member = sp.coo_matrix((np.ones(ok.sum()), (region[ok], np.flatnonzero(ok))),
                           shape=(n_reg, len(region))).tocsr()
    touch = (member @ sps.contacts @ member.T).tolil()
    touch.setdiag(0)
    touch = touch.tocsr()
    big = size >= min_points
    touch = touch[:, big]
    small = np.flatnonzero(~big & (np.diff(touch.indptr) > 0))
    if not len(small):
        return region
    target = np.flatnonzero(big)[np.asarray(touch[small].argmax(axis=1)).ravel()]
    remap = np.arange(n_reg)
    remap[small] = target
    return np.where(ok, remap[np.maximum(region, 0)], -1)


def split_supported(sps: Superpoints, region: np.ndarray, score: np.ndarray, cfg: ObjectConfig
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Things standing on a support surface, split off the object that merged them with it (a
    table with what lies on it, a bed with its pillows). A support: a level of the object's
    planar horizontal superpoints (those at one height: a top comes in many pieces), of
    `support_min_area` or more of top-down cells (levels tried from the most voxels down, up to
    the first smaller one). A thing: a connected group of
    the object's superpoints lying wholly above the support plane, of `min_points` or more, with
    `support_inside` of its top-down cells over the support's, no longer across either of the
    support's axes than `support_max_share` of it, and not one vertical plane (a chair's back,
    a headboard). Returns (region per superpoint, score per region; a thing keeps its object's
    score)."""
    xyz, lab, v = sps.voxel_xyz, sps.voxel_labels, cfg.voxel_size
    mean, normal, thickness, lo, _ = _superpoint_shape(sps)
    cnt = np.bincount(lab, minlength=sps.count)
    points = np.bincount(sps.labels, minlength=sps.count)
    horizontal = (thickness < cfg.plane_thickness) & (np.abs(normal[:, 2]) > 0.9)
    contacts = sps.contacts.tocsr()
    cell = np.floor(xyz[:, :2] / (2 * v)).astype(np.int64)
    region, score = region.copy(), list(score)
    for r in np.unique(region[region >= 0]):
        flat = np.flatnonzero((region == r) & horizontal)
        if not len(flat):
            continue
        # supports are levels: horizontal superpoints at one height (a top is many pieces)
        z = np.array([np.median(xyz[lab == f, 2]) for f in flat])
        level = np.cumsum(np.r_[0, np.diff(np.sort(z)) > 2 * v])[np.argsort(np.argsort(z))]
        for best in np.argsort(-np.bincount(level, weights=cnt[flat])):
            support = np.isin(lab, flat[level == best])
            if len(unique_rows(cell[support])[0]) * (2 * v) ** 2 < cfg.support_min_area:
                break
            z_top = np.median(xyz[support, 2])
            s_xy = xyz[support, :2]
            hull = Delaunay(s_xy[ConvexHull(s_xy).vertices])    # its footprint, under what it holds
            axes = np.linalg.eigh(np.cov(s_xy.T))[1]              # its axes, top-down
            s_len = np.ptp(s_xy @ axes, axis=0)
            members = np.flatnonzero(region == r)
            above = members[(lo[members, 2] >= z_top - 2 * v) & (mean[members, 2] > z_top + 2 * v)]
            comp = connected_components(contacts[above][:, above], directed=False)[1]
            for c in range(comp.max() + 1 if len(above) else 0):
                part = above[comp == c]
                p_xyz = xyz[np.isin(lab, part)]
                if points[part].sum() < cfg.min_points or len(p_xyz) < 4:
                    continue
                inside = (hull.find_simplex(p_xyz[:, :2]) >= 0).mean()
                p_len = np.ptp(p_xyz[:, :2] @ axes, axis=0)
                val, vec = np.linalg.eigh(np.cov(p_xyz.T))
                wall_like = np.sqrt(max(val[0], 0)) < cfg.plane_thickness and abs(vec[2, 0]) < 0.3
                if inside >= cfg.support_inside and not wall_like and \
                        np.all(p_len <= cfg.support_max_share * s_len):
                    region[part] = len(score)
                    score.append(score[r])
    return region, np.asarray(score)


def split_necks(sps: Superpoints, region: np.ndarray, score: np.ndarray,
                geo: GeometricAffinity, cfg: ObjectConfig) -> tuple[np.ndarray, np.ndarray]:
    """Objects cut where two parts of `min_points` or more meet through a narrow neck and
    do not look alike there: K's share (`weak_contact_share`) at object level, for what joined
    while it was small (a piece of a neighbour, a strip of wall) and so grew past K's gate.
    A region's superpoint graph, weighted by voxel contacts, is split into its connected
    components (those under `min_points` stay with the largest part at the end); each part
    is bisected at the lowest-share cut of a sweep over the Fiedler vector of its normalized
    Laplacian (share: the cut's contacts over the smaller side's, by voxels, with all other
    superpoints, structure included). Where that share is under `weak_contact_share` and the
    sides' plain affinity is under `merge_end` (`_unlike`: an armrest meets its sofa flat
    and in one colour, and stays), it is cut and both sides are tried again. Parts keep
    their object's score. Registered before being measured (docs/evaluation.md, 2b)."""
    if not cfg.neck_split or cfg.weak_contact_share <= 0:
        return region, score
    contacts = sps.contacts.tocsr()
    total = np.asarray(contacts.sum(axis=1)).ravel() - contacts.diagonal()
    points = np.bincount(sps.labels, minlength=sps.count)
    voxels = np.bincount(sps.voxel_labels, minlength=sps.count)
    region, score = region.copy(), list(score)
    for r in np.unique(region[region >= 0]):
        members = np.flatnonzero(region == r)
        if points[members].sum() < 2 * cfg.min_points:   # no two parts of min_points: as is
            continue
        w = sp.csr_matrix(contacts[members][:, members], dtype=np.float64)
        w = (w - sp.diags(w.diagonal())).tocsr()
        w.eliminate_zeros()
        stack, done, loose = [np.arange(len(members))], [], []
        while stack:
            part = stack.pop()
            comp = connected_components(w[part][:, part], directed=False)[1]
            size = np.bincount(comp, weights=points[members[part]])
            if len(size) > 1:            # unconnected: its pieces of min_points or more apart
                loose += [part[comp == c] for c in np.flatnonzero(size < cfg.min_points)]
                stack += [part[comp == c] for c in np.flatnonzero(size >= cfg.min_points)]
                continue
            cut = _neck(w[part][:, part], points[members[part]], voxels[members[part]],
                        total[members[part]], cfg)
            if cut is None or not _unlike(geo, members[part[cut]], members[part[~cut]],
                                                sps.count, cfg):
                done.append(part)
            else:
                stack += [part[cut], part[~cut]]
        if not done:
            continue
        done.sort(key=lambda part: -points[members[part]].sum())
        done[0] = np.concatenate([done[0], *loose])   # small pieces stay with the largest
        for part in done[1:]:
            region[members[part]] = len(score)
            score.append(score[r])
    return region, np.asarray(score)


def _unlike(geo: GeometricAffinity, a: np.ndarray, b: np.ndarray, n: int, cfg: ObjectConfig
            ) -> bool:
    """Whether superpoints `a` and `b` (of `n`) would not join on their look alone: their
    plain geometric affinity (no waiver, no damping) is under `merge_end`."""
    member = sp.csr_matrix((np.ones(len(a) + len(b)), (np.r_[np.zeros(len(a), int),
                            np.ones(len(b), int)], np.r_[a, b])), shape=(2, n))
    return bool(geo(np.array([[0, 1]]), member, plain=True)[0] < cfg.merge_end)


def _neck(w: sp.csr_matrix, points: np.ndarray, voxels: np.ndarray, total: np.ndarray,
          cfg: ObjectConfig) -> np.ndarray | None:
    """The side (bool mask) of the lowest-share Fiedler sweep cut of a connected part (`w`:
    its superpoints' contacts, zero diagonal) whose share is under `weak_contact_share`, or
    None."""
    n = w.shape[0]
    if n < 2 or points.sum() < 2 * cfg.min_points:
        return None
    deg = np.asarray(w.sum(axis=1)).ravel()
    order = np.argsort(_fiedler(w, deg))
    wo = w[order][:, order]
    # after each prefix: contacts inside it, across the cut and inside the rest
    inside = np.cumsum(np.asarray(sp.tril(wo, -1).sum(axis=1)).ravel())[:-1]
    across = np.cumsum(deg[order])[:-1] - 2 * inside
    rest = deg.sum() / 2 - inside - across
    t = np.cumsum(total[order])[:-1]
    left_total, right_total = t - 2 * inside, total.sum() - t - 2 * rest
    vox = np.cumsum(voxels[order])[:-1]
    pts = np.cumsum(points[order])[:-1]
    small_total = np.where(vox <= voxels.sum() - vox, left_total, right_total)
    share = across / np.maximum(small_total, 1)
    ok = (pts >= cfg.min_points) & (points.sum() - pts >= cfg.min_points)
    if not ok.any():
        return None
    k = np.flatnonzero(ok)[np.argmin(share[ok])]
    if share[k] >= cfg.weak_contact_share:
        return None
    side = np.zeros(n, dtype=bool)
    side[order[:k + 1]] = True
    return side


DENSE_FIEDLER_MAX = 500     # superpoints; larger parts get a sparse eigensolver (eigh is cubic)


def _fiedler(w: sp.csr_matrix, deg: np.ndarray) -> np.ndarray:
    """The Fiedler vector of a connected graph's normalized Laplacian, scaled by D^-1/2 (its
    order is the sweep's): dense `eigh` up to `DENSE_FIEDLER_MAX` nodes, above it `eigsh` on
    D^-1/2 W D^-1/2, whose second largest eigenvector it is (a fixed start: deterministic)."""
    inv = 1 / np.sqrt(np.maximum(deg, 1e-12))
    if w.shape[0] <= DENSE_FIEDLER_MAX:
        lap = np.eye(w.shape[0]) - inv[:, None] * w.toarray() * inv[None, :]
        return np.linalg.eigh(lap)[1][:, 1] * inv
    a = sp.diags(inv) @ w @ sp.diags(inv)
    start = np.random.default_rng(0).uniform(0.5, 1.5, w.shape[0])
    _, vec = eigsh(a, k=2, which="LA", v0=start)
    return vec[:, 0] * inv


def _superpoint_shape(sps: Superpoints) -> tuple[np.ndarray, ...]:
    """Per superpoint: voxel mean, plane normal (smallest PCA axis), thickness (std along it),
    and the min and max corners of its voxels."""
    xyz, lab, n = sps.voxel_xyz, sps.voxel_labels, sps.count
    cnt = np.bincount(lab, minlength=n).astype(np.float64)
    mean = _mean_rows(xyz, lab, n)
    d = xyz - mean[lab]
    cov = np.zeros((n, 3, 3))
    np.add.at(cov, lab, d[:, :, None] * d[:, None, :])
    eigval, eigvec = np.linalg.eigh(cov / np.maximum(cnt, 1)[:, None, None])
    lo, hi = np.full((n, 3), np.inf), np.full((n, 3), -np.inf)
    np.minimum.at(lo, lab, xyz)
    np.maximum.at(hi, lab, xyz)
    return mean, eigvec[:, :, 0], np.sqrt(np.maximum(eigval[:, 0], 0)), lo, hi


def compact_segments(sps: Superpoints, region: np.ndarray, structure: np.ndarray,
                     sizes: np.ndarray, cfg: ObjectConfig) -> np.ndarray:
    """(regions,) True for segments under `min_points` that are still objects: at least
    `compact_min_points` points, `compact_min_height` tall and as wide across their second
    axis (not a sliver), not flat (across their flattest axis a tenth of that width or more: a
    curved or boxy patch, not a piece of a plane), with at most half of their voxels within two
    voxels of structure.
    `absorb_small` has already joined every small segment touching a large one, so these stand
    alone: an obstacle seen by a few points, where the leftovers of walls, jambs and ceilings
    lie along the structure they came from."""
    out = np.zeros(len(sizes), dtype=bool)
    small = np.flatnonzero((sizes >= cfg.compact_min_points) & (sizes < cfg.min_points))
    if not len(small) or not structure.any():
        return out
    vox_region = region[sps.voxel_labels]
    near_structure = cKDTree(sps.voxel_xyz[structure[sps.voxel_labels]])
    for r in small:
        p = sps.voxel_xyz[vox_region == r]
        if len(p) < 3 or np.ptp(p[:, 2]) < cfg.compact_min_height:
            continue
        spread = np.sort(np.sqrt(np.maximum(np.linalg.eigvalsh(np.cov(p.T)), 0)))
        near = near_structure.query(p, distance_upper_bound=2 * cfg.voxel_size)[0] < np.inf
        # 4 std across the second axis is about its width (an even spread w has std w / 3.5)
        out[r] = (4 * spread[1] >= cfg.compact_min_height and spread[0] >= 0.1 * spread[1]
                  and near.mean() <= 0.5)
    return out


def detach_structure(xyz: np.ndarray, labels: np.ndarray, cfg: ObjectConfig,
                     keep: np.ndarray | None = None) -> np.ndarray:
    """Cut off what an object kept of the structure it touches (those points become -1):
    - a sliver: the points above its typical top + `sliver_rise` in the few top-down cells
      (<= `sliver_share`) that rise that high (a door jamb merged with a carton);
    - a lintel: everything above an empty height band of `lintel_gap` when that part starts
      `lintel_height` or more above the object's bottom (the lintel over a screen).
    Objects left under `min_points` points are dropped, except those `keep` marks ((objects,)
    bool: compact small ones) that lost nothing."""
    out = labels.copy()
    for k in range(labels.max() + 1):
        idx = np.flatnonzero(out == k)
        if not len(idx):
            continue
        z = xyz[idx, 2]
        out[idx[_lintel(z, cfg) | _sliver(xyz[idx], cfg)]] = -1
    n = labels.max() + 1
    size = np.bincount(out[out >= 0], minlength=n)
    whole = keep if keep is not None else np.zeros(n, dtype=bool)
    whole = whole & (size == np.bincount(labels[labels >= 0], minlength=n))
    kept = np.flatnonzero((size >= cfg.min_points) | whole)
    remap = np.full(labels.max() + 2, -1)
    remap[kept] = np.arange(len(kept))
    return remap[out]


def _lintel(z: np.ndarray, cfg: ObjectConfig) -> np.ndarray:
    order = np.sort(z)
    gaps = np.diff(order)
    big = np.flatnonzero((gaps >= cfg.lintel_gap) & (order[1:] - order[0] >= cfg.lintel_height))
    if not len(big):
        return np.zeros(len(z), bool)
    return z >= order[big[0] + 1]


def _sliver(p: np.ndarray, cfg: ObjectConfig) -> np.ndarray:
    cell = np.floor(p[:, :2] / cfg.sliver_cell).astype(np.int64)
    inv = unique_rows(cell)[1]
    top = np.full(inv.max() + 1, -np.inf)
    np.maximum.at(top, inv, p[:, 2])
    typical = np.percentile(top, 100 * (1 - cfg.sliver_share))
    rising = top > typical + cfg.sliver_rise
    if not rising.any() or rising.mean() > cfg.sliver_share:
        return np.zeros(len(p), bool)
    return rising[inv] & (p[:, 2] > typical + 0.5 * cfg.sliver_rise)


# --- object nodes --------------------------------------------------------------------------


def _object(cloud: FusedCloud, idx: np.ndarray, score: float, cfg: ObjectConfig) -> ObjectSegment:
    xyz = cloud.xyz[idx]
    label = None
    if cfg.oracle_labels and cloud.semantic is not None:
        sem = cloud.semantic[idx]
        sem = sem[sem > 0]
        if len(sem):
            values, counts = np.unique(sem, return_counts=True)
            top = int(values[counts.argmax()])
            label = cloud.label_names.get(top, str(top))
    return ObjectSegment(points_idx=idx, centroid=xyz.mean(axis=0), bbox_min=xyz.min(axis=0),
                         bbox_max=xyz.max(axis=0), n_points=len(idx),
                         color=cloud.rgb[idx].mean(axis=0).round().astype(np.uint8), label=label,
                         caption=f"a {label}" if label else None, embedding=None, views=[],
                         score=score)


def _attach_views(objects: list[ObjectSegment], labels: np.ndarray, cloud: FusedCloud,
                  cfg: ObjectConfig) -> None:
    """Up to `views_per_object` views per object, most visible points first, each with crops
    around the object's visible pixels at `crop_scales` growing scales (1 + ratio * step)."""
    if not objects or not cloud.views:
        return
    per_view = []
    for view in cloud.views:
        obj = labels[view.point_idx]
        on = obj >= 0
        per_view.append((obj[on], view.pixel[on]))
    visible = np.array([np.bincount(o, minlength=len(objects)) for o, _ in per_view])
    for k, ob in enumerate(objects):
        order = np.argsort(-visible[:, k], kind="stable")[:cfg.views_per_object]
        for vi in order[visible[order, k] >= cfg.min_visible_points]:
            view = cloud.views[vi]
            obj, pix = per_view[vi]
            u, v = pix[obj == k] % view.width, pix[obj == k] // view.width
            ob.views.append(ObjectView(view_index=view.index, n_visible=int(visible[vi, k]),
                                       crops=_crops(u, v, view.width, view.height, cfg)))


def _crops(u: np.ndarray, v: np.ndarray, width: int, height: int, cfg: ObjectConfig
           ) -> list[tuple[int, int, int, int]]:
    cu, cv = (u.min() + u.max() + 1) / 2, (v.min() + v.max() + 1) / 2
    hw, hh = max(u.max() + 1 - u.min(), 8) / 2, max(v.max() + 1 - v.min(), 8) / 2
    boxes = []
    for step in range(cfg.crop_scales):
        f = 1 + cfg.crop_scale_ratio * step
        boxes.append((int(max(cu - hw * f, 0)), int(max(cv - hh * f, 0)),
                      int(min(np.ceil(cu + hw * f), width)),
                      int(min(np.ceil(cv + hh * f), height))))
    return boxes


def _embed(objects: list[ObjectSegment], cloud: FusedCloud, embedder: Embedder) -> None:
    """Object embedding: the normalised mean of its crops' image embeddings."""
    by_index = {view.index: view for view in cloud.views}
    for ob in objects:
        crops = [by_index[ov.view_index].color[v0:v1, u0:u1]
                 for ov in ob.views for (u0, v0, u1, v1) in ov.crops]
        if not crops:
            continue
        vec = np.asarray(embedder.embed_images(crops), dtype=np.float64).mean(axis=0)
        ob.embedding = (vec / max(np.linalg.norm(vec), 1e-12)).astype(np.float32)
