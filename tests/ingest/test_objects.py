"""Object stage: rendered boxes (view-based affinities), a generated house, and the real ScanNet
scene0000_00 point cloud (geometric affinities) scored with the paper's instance-AP protocol."""
import numpy as np
import pytest
import scipy.sparse as sp
from scipy.spatial import cKDTree

from ingest.config import FusionConfig
from ingest.fusion import FusedCloud, fuse
from ingest.instance_ap import instance_ap
from ingest.masks import GraphMaskProvider
from ingest.objects import ObjectConfig, build_objects

from rendered_boxes import look_at, render

BOXES = [((-1.0, -0.4, 0.0), (-0.4, 0.2, 0.6), (200, 40, 40)),
         ((0.4, -0.3, 0.0), (0.9, 0.5, 0.4), (40, 60, 200))]


@pytest.fixture(scope="module")
def two_boxes() -> FusedCloud:
    cloud = fuse(render(BOXES), FusionConfig(voxel_size=0.02, pixel_stride=1))
    cloud.label_names = {1: "floor", 2: "red box", 3: "blue box"}
    return cloud


def _without_views(cloud: FusedCloud) -> FusedCloud:
    return FusedCloud(xyz=cloud.xyz, rgb=cloud.rgb, normals=cloud.normals,
                      semantic=cloud.semantic, instance=cloud.instance,
                      label_names=cloud.label_names)


def test_two_boxes_on_a_floor_are_two_objects(two_boxes):
    steps = []
    r = build_objects(two_boxes, ObjectConfig(geometric_support=False),
                      mask_provider=GraphMaskProvider(), progress=lambda s, f: steps.append(s))
    assert r.stats["affinity"].startswith("views (graph-felzenszwalb")
    assert len(r.objects) == 2
    by_label = {o.label: o for o in r.objects}
    assert set(by_label) == {"red box", "blue box"}              # oracle names, after the fact
    for lo, hi, _ in BOXES:
        k = int(np.argmin([np.linalg.norm(o.centroid[:2] - np.add(lo, hi)[:2] / 2)
                           for o in r.objects]))
        ob = r.objects[k]
        np.testing.assert_allclose(ob.bbox_min, lo, atol=0.05)
        np.testing.assert_allclose(ob.bbox_max, hi, atol=0.05)
        assert ob.n_points == len(ob.points_idx) == int((r.labels == k).sum())
    # the floor is structure: no floor point belongs to an object
    assert (r.labels[two_boxes.instance == 1] == -1).mean() > 0.99
    assert {"superpoints", "masks", "merging", "objects"} <= set(steps)
    assert r.stats["oracle_labels"] is True


def test_object_views_and_crops(two_boxes):
    r = build_objects(two_boxes)
    for ob in r.objects:
        assert 1 <= len(ob.views) <= 10
        counts = [v.n_visible for v in ob.views]
        assert counts == sorted(counts, reverse=True)
        for v in ob.views:
            assert len(v.crops) == 5
            areas = [(u1 - u0) * (v1 - v0) for u0, v0, u1, v1 in v.crops]
            assert areas == sorted(areas) and areas[0] > 0         # growing context
            assert all(0 <= u0 < u1 <= 160 and 0 <= v0 < v1 <= 120 for u0, v0, u1, v1 in v.crops)


class _CountingEmbedder:
    has_image_tower = True

    def __init__(self):
        self.calls = []

    def embed_images(self, images):
        self.calls.append(len(images))
        # a fixed, image-dependent vector: mean colour and size
        return np.array([[*im.reshape(-1, 3).mean(axis=0), im.shape[0] * im.shape[1] / 1e4]
                         for im in images])


def test_embedding_from_the_image_tower(two_boxes):
    emb = _CountingEmbedder()
    r = build_objects(two_boxes, embedder=emb)
    assert emb.calls == [sum(len(v.crops) for v in o.views) for o in r.objects]
    for ob in r.objects:
        assert ob.embedding.shape == (4,) and np.isclose(np.linalg.norm(ob.embedding), 1.0)
    red = next(o for o in r.objects if o.label == "red box")
    assert red.embedding[0] > red.embedding[2]                   # its crops are mostly red
    assert r.stats["embedded"] is True


def test_point_cloud_source_uses_geometry(two_boxes):
    r = build_objects(_without_views(two_boxes))
    assert r.stats["affinity"].startswith("geometry")
    assert r.stats["mask_provider"] is None
    assert all(not o.views and o.embedding is None for o in r.objects)
    # each box is covered by its objects, and no object mixes the two boxes
    for inst in (2, 3):
        assert (r.labels[two_boxes.instance == inst] >= 0).mean() > 0.9
    for k in range(len(r.objects)):
        assert len(set(two_boxes.instance[r.labels == k]) - {1}) == 1


def test_generated_house_view_affinities():
    """A generated house (`synthetic` source, scanned along its trajectory): objects match the
    renderer's instances (AP printed; a broken segmentation scores near 0)."""
    from ingest.sources import open_source
    from ingest.sources.synthetic.categories import LABEL_NAMES

    source = open_source("synthetic:seed=1,rooms=3,width=240,height=180,stride=8")
    cloud = fuse(source.frames(), FusionConfig(voxel_size=0.04, pixel_stride=2))
    cloud.label_names = LABEL_NAMES
    r = build_objects(cloud)
    ap = instance_ap(cloud.instance, None, r.labels + 1)
    print(f"generated house: {len(r.objects)} objects, {r.stats['affinity']}, {ap.as_dict()}")
    assert r.stats["affinity"].startswith("views")
    assert ap.ap50 > 0.4 and ap.ap25 > 0.5
    # oracle labels name what was built: most objects are furniture, not leftover structure
    labels = [o.label for o in r.objects]
    assert sum(lab not in ("wall", "floor", "ceiling") for lab in labels) > len(labels) / 2


def test_scannet_scene0000_00_instance_ap(scannet_cloud):
    pc = scannet_cloud
    cloud = FusedCloud(xyz=pc.xyz, rgb=pc.rgb, semantic=pc.semantic, instance=pc.instance)
    r = build_objects(cloud)
    ap = instance_ap(pc.instance, pc.semantic, r.labels + 1)
    print(f"ScanNet scene0000_00: {len(r.objects)} objects, AP {ap.ap:.3f}, AP50 {ap.ap50:.3f}, "
          f"AP25 {ap.ap25:.3f} ({r.stats['affinity']}; paper, 2D masks: HERO 14.1 mAP)")
    assert r.stats["affinity"].startswith("geometry")
    assert len(r.objects) >= 30
    assert ap.ap50 > 0.1 and ap.ap25 > 0.3
    # floor and walls are removed by geometry, not labels (walls broken up by furniture and
    # corners partly survive as segments; they are excluded from the AP like the paper's)
    free_floor, free_wall = [(r.labels[pc.semantic == c] == -1).mean() for c in (2, 1)]
    print(f"points in no object: floor {free_floor:.2f}, wall {free_wall:.2f}")
    assert free_floor > 0.8 and free_wall > 0.25


def test_scannet_voxelised_prediction_transferred_by_5nn(scannet_cloud):
    """The paper's protocol when predictions live on a voxelised cloud: labels move to the GT
    points by a 5-NN vote."""
    from ingest.instance_ap import transfer_labels

    pc = scannet_cloud
    _, first = np.unique(np.floor(pc.xyz / 0.05).astype(np.int64), axis=0, return_index=True)
    r = build_objects(FusedCloud(xyz=pc.xyz[first], rgb=pc.rgb[first]))
    pred = transfer_labels(pc.xyz[first], r.labels + 1, pc.xyz, k=5)
    ap = instance_ap(pc.instance, pc.semantic, pred)
    print(f"ScanNet scene0000_00 at 5 cm, 5-NN transfer: {len(first)} points, "
          f"{len(r.objects)} objects, AP {ap.ap:.3f}, AP50 {ap.ap50:.3f}, AP25 {ap.ap25:.3f}")
    assert r.stats["oracle_labels"] is False and all(o.label is None for o in r.objects)
    assert ap.ap50 > 0.1 and ap.ap25 > 0.3


def test_paper_literal_view_affinity_under_merges(two_boxes):
    """The paper's 1/m average of w cos (weighted_mean=False) stays below its own thresholds on
    box faces seen at grazing angles, so boxes fall apart into faces; the default normalised
    mean joins them (see ViewAffinity)."""
    literal = build_objects(two_boxes, ObjectConfig(weighted_mean=False, geometric_support=False))
    default = build_objects(two_boxes, ObjectConfig(geometric_support=False))
    assert len(literal.objects) > len(default.objects) == 2


def test_small_regions_join_the_neighbour_they_touch_most():
    from types import SimpleNamespace

    import scipy.sparse as sp

    from ingest.objects import absorb_small

    # superpoints 0..4 with 200, 200, 30, 30, 30 points; regions = superpoints except 4 (-1,
    # structure). Superpoint 2 touches 0 (5 contacts) and 1 (2); 3 touches only structure 4.
    labels = np.repeat(np.arange(5), [200, 200, 30, 30, 30])
    contacts = np.zeros((5, 5))
    contacts[2, 0] = contacts[0, 2] = 5
    contacts[2, 1] = contacts[1, 2] = 2
    contacts[3, 4] = contacts[4, 3] = 9
    sps = SimpleNamespace(labels=labels, contacts=sp.csr_matrix(contacts))
    region = absorb_small(np.array([0, 1, 2, 3, -1]), sps, min_points=100)
    assert region.tolist() == [0, 1, 0, 3, -1]


def test_big_table_top_is_not_floor():
    """A table top covering most of a partial scan's footprint stays an object; the floor
    below it is structure."""
    g = np.arange(-1.0, 1.0, 0.02)
    x, y = np.meshgrid(g, g)
    floor = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    t = np.arange(-0.7, 0.7, 0.02)
    tx, ty = np.meshgrid(t, t)
    top = np.c_[tx.ravel(), ty.ravel(), np.full(tx.size, 0.75)]
    xyz = np.concatenate([floor, top])
    rgb = np.concatenate([np.full((len(floor), 3), 90), np.full((len(top), 3), 180)])
    r = build_objects(FusedCloud(xyz=xyz, rgb=rgb.astype(np.uint8)))
    assert (r.labels[:len(floor)] == -1).all()
    assert (r.labels[len(floor):] >= 0).mean() > 0.95


def _box_surface(lo, hi, step: float = 0.02) -> np.ndarray:
    """Points on a box's faces but its bottom, on a `step` grid."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    faces = []
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        gu, gv = np.meshgrid(np.arange(lo[u], hi[u] + 1e-9, step), np.arange(lo[v], hi[v] + 1e-9, step))
        for side in ((hi,) if axis == 2 else (lo, hi)):
            p = np.empty((gu.size, 3))
            p[:, u], p[:, v], p[:, axis] = gu.ravel(), gv.ravel(), side[axis]
            faces.append(p)
    return np.unique(np.concatenate(faces).round(4), axis=0)


def test_box_in_a_doorway_is_its_own_object():
    """A box standing in a 0.9 m gap between two 14 cm walls, 3 cm from each jamb: the jambs
    (the walls' end faces, between their two faces) are structure, so the box does not grow
    into them (it did, into a 2.4 m tall 'object' no navigation stage would call movable)."""
    box = ((-0.42, -0.25, 0.0), (0.42, 0.25, 0.6))
    walls = [_box_surface((-2.0, -0.07, 0.0), (-0.45, 0.07, 2.4)),
             _box_surface((0.45, -0.07, 0.0), (2.0, 0.07, 2.4))]
    g = np.arange(-2.0, 2.0, 0.02)
    floor = np.c_[np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2), np.zeros(g.size ** 2)]
    floor = floor[(np.abs(floor[:, 1]) > 0.07) &
                  ((np.abs(floor[:, 0]) > 0.42) | (np.abs(floor[:, 1]) > 0.25))]
    xyz = np.concatenate([floor, *walls, _box_surface(*box)])
    part = np.repeat([0, 1, 1, 2], [len(floor), len(walls[0]), len(walls[1]), len(xyz) - len(floor)
                                    - len(walls[0]) - len(walls[1])])
    rgb = np.array([[120, 120, 120], [200, 190, 170], [170, 120, 70]], dtype=np.uint8)[part]
    cams = np.array([[a, b, 1.5] for a in (-1.2, 0.0, 1.2) for b in (-1.2, 1.2)])
    r = build_objects(FusedCloud(xyz=xyz, rgb=rgb, camera_positions=cams))
    k = np.bincount(r.labels[(part == 2) & (r.labels >= 0)]).argmax()
    ob = r.objects[k]
    assert (r.labels[part == 2] == k).mean() > 0.95
    assert (part[r.labels == k] == 1).mean() < 0.02              # hardly any wall in it
    np.testing.assert_allclose(ob.bbox_min, box[0], atol=0.05)
    np.testing.assert_allclose(ob.bbox_max, box[1], atol=0.05)
    jamb = (part == 1) & np.isclose(np.abs(xyz[:, 0]), 0.45)
    assert (r.labels[jamb] >= 0).mean() < 0.5                    # the jambs are mostly structure


def test_structure_an_object_kept_is_cut_off():
    from ingest.objects import detach_structure

    rng = np.random.default_rng(0)
    box = rng.uniform((0.0, 0.0, 0.0), (0.8, 0.5, 0.6), (800, 3))        # a carton
    jamb = rng.uniform((-0.02, 0.0, 0.0), (0.0, 0.1, 2.0), (60, 3))      # a door-jamb sliver
    screen = rng.uniform((3.0, 0.0, 0.0), (3.9, 0.3, 1.3), (800, 3))     # a screen ...
    lintel = rng.uniform((3.0, 0.0, 2.0), (3.9, 0.3, 2.2), (300, 3))     # ... and the lintel
    chair = np.vstack([rng.uniform((6.0, 0.0, 0.0), (6.5, 0.5, 0.45), (600, 3)),   # seat
                       rng.uniform((6.0, 0.4, 0.45), (6.5, 0.5, 0.9), (300, 3))])   # back
    xyz = np.vstack([box, jamb, screen, lintel, chair])
    labels = np.repeat([0, 0, 1, 1, 2], [800, 60, 800, 300, 900])
    out = detach_structure(xyz, labels, ObjectConfig())
    assert (out[:800] == 0).all() and (out[1960:] == 2).all()     # carton body, chair whole
    assert xyz[out == 0, 2].max() <= 0.6 + 0.2                   # the jamb above it is gone
    assert (out[860:1660] == 1).all() and (out[1660:1960] == -1).all()   # lintel cut off
    # an object left too small is dropped and the others renumbered
    few = detach_structure(xyz, np.where(labels == 0, 0, np.where(labels == 1, -1, 1)),
                           ObjectConfig(min_points=2000))
    assert (few == -1).all()


def test_objects_dropped_by_detaching_leave_no_empty_object():
    """On this small house, cutting off structure leaves one merged object under min_points,
    so it is dropped: every object built has its points (it used to fail on an empty one)."""
    from ingest.sources import open_source

    cloud = fuse(open_source("synthetic:seed=1,rooms=3,width=128,height=96,stride=20").frames(),
                 FusionConfig())
    cfg = ObjectConfig()
    result = build_objects(cloud, cfg)
    assert len(result.objects) == result.labels.max() + 1 >= 10
    for k, ob in enumerate(result.objects):
        assert np.array_equal(ob.points_idx, np.flatnonzero(result.labels == k))
        # under min_points only as a compact segment (`compact_segments`), never emptied
        assert ob.n_points >= cfg.compact_min_points and np.isfinite(ob.centroid).all()
        assert 0 < ob.score <= 1


def _grid(lo, hi, step=0.03):
    axes = [np.arange(a, b + 1e-9, step) if b > a else np.array([a]) for a, b in zip(lo, hi)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _coloured_cloud(parts, colours):
    """One cloud of `parts` (point arrays), each in its colour, with 2 mm of noise (seed 0);
    and per point the index of its part."""
    xyz = np.concatenate(parts) + np.random.default_rng(0).normal(
        scale=0.002, size=(sum(map(len, parts)), 3))
    rgb = np.concatenate([np.tile(c, (len(p), 1)) for c, p in zip(colours, parts)]).astype(np.uint8)
    return FusedCloud(xyz=xyz, rgb=rgb), np.repeat(np.arange(len(parts)), [len(p) for p in parts])


def _box_surface(lo, hi):
    """The five visible faces of an axis-aligned box standing on the floor."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    faces = [((x0, y0, z1), (x1, y1, z1)), ((x0, y0, z0), (x0, y1, z1)),
             ((x1, y0, z0), (x1, y1, z1)), ((x0, y0, z0), (x1, y0, z1)),
             ((x0, y1, z0), (x1, y1, z1))]
    return np.unique(np.round(np.concatenate([_grid(a, b) for a, b in faces]), 4), axis=0)


def test_room_with_two_boxes_and_a_ball_seen_by_few_points():
    """Hand-built geometry-only room: a floor and a wall, a box against the wall, a box
    standing free and a ball of which only a patch of 30-odd points was seen. The ball is an
    object of its own; the box at the wall holds no wall point; floor and wall are no object."""
    rng = np.random.default_rng(0)
    floor = _grid((-2, -2, 0), (2, 2, 0))
    wall = _grid((-2, 2, 0), (2, 2, 2.5))
    at_wall = _box_surface((-1.2, 1.4, 0.03), (-0.5, 1.97, 0.8))
    free = _box_surface((0.4, -1.0, 0.03), (0.9, -0.5, 0.5))
    # the ball (r = 0.3 at (-0.6, -0.9)): the cap seen from a camera in -y, about 35 points
    d = rng.normal(size=(4000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    cap = d[d @ np.array([0.0, -1.0, 0.0]) > 0.93]
    ball = np.unique(np.round((np.array([-0.6, -0.9, 0.3]) + 0.3 * cap) / 0.03) * 0.03, axis=0)
    parts = [floor, wall, at_wall, free, ball]
    xyz = np.concatenate(parts) + rng.normal(scale=0.002, size=(sum(map(len, parts)), 3))
    colours = [(120, 120, 120), (230, 230, 220), (150, 90, 40), (40, 60, 200), (220, 40, 30)]
    rgb = np.concatenate([np.tile(c, (len(p), 1)) for c, p in zip(colours, parts)]).astype(np.uint8)
    part = np.repeat(np.arange(len(parts)), [len(p) for p in parts])
    assert 20 <= len(ball) < 100

    r = build_objects(FusedCloud(xyz=xyz, rgb=rgb))
    owner = [set(part[r.labels == k]) for k in range(len(r.objects))]
    print(f"{len(ball)} ball points; objects by part: {owner}")
    assert {4} in owner                                    # the ball, alone
    ball_object = owner.index({4})
    assert (r.labels[part == 4] == ball_object).mean() > 0.8
    # every object holds one part: the box at the wall took no wall, the boxes are not merged;
    # most of each box is built (its faces may still be apart: without views, normals facing
    # away from the room's centre are oriented inwards and its edges look concave)
    assert all(len(o) == 1 for o in owner)
    for box in (2, 3):
        assert (r.labels[part == box] >= 0).mean() > 0.9
    assert (r.labels[part == 0] == -1).mean() > 0.95 and (r.labels[part == 1] == -1).mean() > 0.95
    # its confidence carries the few-point discount (the boxes' faces, each one plane, are
    # discounted for flatness instead, so they no longer rank above it)
    ob = r.objects[ball_object]
    assert 0 < ob.score <= ob.n_points / (ob.n_points + ObjectConfig().min_points)
    # without the compact rule the ball is dropped, as before
    old = build_objects(FusedCloud(xyz=xyz, rgb=rgb), ObjectConfig(compact_min_points=100))
    assert (old.labels[part == 4] == -1).all()


def test_scannet_through_the_pointcloud_source_path(scannet_cloud):
    """scene0000_00 as the `pointcloud` source builds it (per-point normals estimated, no
    views): instance mask AP and box AP (bench/scannet_instances.py's protocol). Before the
    normal alignment and the size-aware confidence: mask AP25 0.42, box AP25 0.22 / AP50 0.06."""
    from bench.scannet_instances import MIN_POINTS, box_ap, gt_boxes
    from ingest.fusion import from_point_cloud
    from ingest.sources.base import PointCloud

    pc = scannet_cloud
    r = build_objects(from_point_cloud(PointCloud(xyz=pc.xyz, rgb=pc.rgb)))
    mask = instance_ap(pc.instance, pc.semantic, r.labels + 1,
                       {k + 1: o.score for k, o in enumerate(r.objects)})
    scored = [o for o in r.objects if o.n_points >= MIN_POINTS]
    pred = np.array([np.r_[o.bbox_min, o.bbox_max] for o in scored])
    scores = np.array([o.score for o in scored])
    gt = gt_boxes(pc.xyz, pc.instance, pc.semantic)
    ap25, ap50 = box_ap(gt, pred, scores, 0.25), box_ap(gt, pred, scores, 0.5)
    print(f"pointcloud path: {len(r.objects)} objects, mask {mask.as_dict()}, "
          f"box AP25 {ap25:.3f} AP50 {ap50:.3f}")
    assert mask.ap25 > 0.45 and ap25 > 0.4 and ap50 > 0.15
    assert all(0 < o.score < 1 for o in r.objects)


def test_wall_piece_beside_a_door_is_structure():
    """A wall with a 0.9 m door: the piece on the far side of the door is 0.85 m long and seen
    only from 0.6 to 2.1 m (a carton hides its foot, its top was not scanned), so by its own
    extent it is no wall; it lies in the wall's plane, so it is structure. A wardrobe as tall,
    0.1 m in front of the wall, keeps what it had."""
    floor = _grid((-2, -2, 0), (2, 0, 0))
    wall = _grid((-2, 0, 0), (-0.45, 0, 2.5))
    piece = _grid((0.45, 0, 0.6), (1.3, 0, 2.1))
    front = _box_surface((-1.6, -0.6, 0.03), (-0.8, -0.1, 1.9))
    parts = [floor, wall, piece, front]
    cloud, part = _coloured_cloud(
        parts, [(120, 120, 120), (230, 230, 220), (230, 230, 220), (150, 90, 40)])
    r = build_objects(cloud)
    assert (r.labels[part == 2] == -1).mean() > 0.95
    # without the in-plane rule the piece was an object; the wardrobe is the same either way
    old = build_objects(cloud, ObjectConfig(wall_max_gap=-1.0))
    assert (old.labels[part == 2] >= 0).mean() > 0.5
    assert (r.labels[part == 3] >= 0).mean() == (old.labels[part == 3] >= 0).mean() > 0.5


def test_view_affinity_needs_regions_to_touch(two_boxes):
    """Masks alone do not join regions that barely touch in 3-D: the view affinity of a pair
    is scaled by its voxel contacts over `min_view_contacts` (pairs of the order-2 graph that
    do not touch score 0), and unchanged for pairs touching along a full edge."""
    import scipy.sparse as sp

    from ingest.objects import GeometricAffinity, ViewAffinity, _seen_from
    from ingest.superpoints import compute_superpoints

    cfg = ObjectConfig(geometric_support=False)
    sps = compute_superpoints(two_boxes.xyz, two_boxes.rgb, cfg, normals=two_boxes.normals,
                              viewpoints=_seen_from(two_boxes))
    edges = sps.edges(2)
    member = sp.identity(sps.count, format="csr")
    geo = GeometricAffinity(sps, cfg)
    new = ViewAffinity(sps, two_boxes, GraphMaskProvider(), cfg, geo, lambda s, f: None)
    plain = ViewAffinity(sps, two_boxes, GraphMaskProvider(),
                         ObjectConfig(geometric_support=False, min_view_contacts=0), geo,
                         lambda s, f: None)
    a, b = new(edges, member), plain(edges, member)
    touch = np.asarray(sps.contacts[edges[:, 0], edges[:, 1]]).ravel()
    assert (touch == 0).any() and (touch >= cfg.min_view_contacts).any()
    assert (a[touch == 0] == 0).all()
    full = touch >= cfg.min_view_contacts
    np.testing.assert_allclose(a[full], b[full])
    part = (touch > 0) & ~full
    assert (b[part] > 0).any()
    np.testing.assert_allclose(a[part], b[part] * touch[part] / cfg.min_view_contacts)


def test_upper_wall_above_furniture_is_structure():
    """A wall seen only above a row of cabinets (1.0 m of it, under the 1.5 m a wall needs)
    reaching the scan's top at ceiling height is structure; the cabinets in front keep their
    points. Raising `ceiling_min_height` over the scan turns the rule off: the piece is an
    object then."""
    floor = _grid((-2, -2, 0), (2, 0, 0))
    side = _grid((-2, -2, 0), (-2, 0, 2.6))                      # a full wall: the scan's top
    upper = _grid((-1.9, 0, 1.6), (1.5, 0, 2.6))                 # seen above the cabinets only
    cabinets = _box_surface((-1.9, -0.6, 0.03), (1.5, -0.03, 1.55))
    parts = [floor, side, upper, cabinets]
    cloud, part = _coloured_cloud(
        parts, [(120, 120, 120), (230, 230, 220), (225, 225, 215), (150, 90, 40)])
    r = build_objects(cloud)
    assert (r.labels[part == 2] == -1).mean() > 0.95
    assert (r.labels[part == 3] >= 0).mean() > 0.9
    old = build_objects(cloud, ObjectConfig(ceiling_min_height=3.0))
    assert (old.labels[part == 2] >= 0).mean() > 0.5


def test_normal_spread_ranks_single_faces_below_boxes():
    """The flatness factor of the confidence, hand-checked: one plane (either normal sign) 0
    (floored at 0.01), two perpendicular faces of equal size sqrt(0.75), a box's three face
    directions equally seen 1."""
    from ingest.objects import _normal_spread

    x, y, z = np.eye(3)
    assert _normal_spread(np.array([z, -z, z])) == pytest.approx(0.01)
    assert _normal_spread(np.array([x, y] * 5)) == pytest.approx(np.sqrt(0.75))
    assert _normal_spread(np.array([x, -y, z, -x, y, -z])) == pytest.approx(1.0)


def _surface(lo, hi, step=0.02):
    """Points on the faces of the box `lo`..`hi` (a face where lo == hi on an axis: a plane)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    axes = [np.arange(a, b + step / 2, step) if b > a else np.array([a]) for a, b in zip(lo, hi)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    on_face = np.zeros(len(grid), bool)
    for k in range(3):
        on_face |= np.isclose(grid[:, k], lo[k]) | np.isclose(grid[:, k], hi[k])
    return grid[on_face]


def _split_on_support(parts):
    """`split_supported` on the superpoints of `parts` (point arrays) merged as one region:
    per part, the set of regions its points end up in."""
    from ingest.objects import split_supported
    from ingest.superpoints import compute_superpoints

    cfg = ObjectConfig()
    xyz = np.concatenate(parts)
    owner = np.repeat(np.arange(len(parts)), [len(p) for p in parts])
    sps = compute_superpoints(xyz, np.full((len(xyz), 3), 128, np.uint8), cfg)
    region, score = split_supported(sps, np.zeros(sps.count, np.int64), np.array([0.7]), cfg)
    assert np.all(score == 0.7)                     # a thing keeps its object's confidence
    return [set(region[sps.labels[owner == k]].tolist()) for k in range(len(parts))]


def test_things_on_a_table_are_split_off_it():
    """A table (1.2 x 0.8 m top at 0.75 m, four legs) merged with a box standing on it: the box
    becomes its own region, the top and the legs stay together."""
    top = _surface((0, 0, 0.75), (1.2, 0.8, 0.75))
    legs = [_surface((x, y, 0), (x + 0.04, y + 0.04, 0.73)) for x in (0, 1.16) for y in (0, 0.76)]
    box = _surface((0.4, 0.3, 0.76), (0.64, 0.5, 0.96))
    box = box[box[:, 2] > 0.77]                     # its bottom is hidden on the table
    top_r, *leg_r, box_r = _split_on_support([top, *legs, box])
    assert top_r == {0} and all(r == {0} for r in leg_r)
    assert len(box_r) == 1 and box_r != {0}


def test_a_chair_back_and_a_wide_cover_stay_with_their_support():
    """What rises from a support as one vertical plane (a chair's back, here narrower than the
    seat) or spans most of it (a mattress on a bed frame) is part of the object, not a thing
    on it."""
    seat = _surface((0, 0, 0.45), (0.6, 0.6, 0.45))
    back = _surface((0.15, 0.58, 0.47), (0.45, 0.58, 0.95))
    frame = _surface((0, 0, 0.3), (1.6, 2.0, 0.3))
    mattress = _surface((0.05, 0.05, 0.32), (1.55, 1.95, 0.5))
    assert _split_on_support([seat, back]) == [{0}, {0}]
    assert _split_on_support([frame, mattress]) == [{0}, {0}]


def test_contact_share_counts_points_next_to_another_object():
    """By hand: three rows of 10 points, 10 cm apart; rows 0 and 1 meet end to end (their end
    points 10 cm apart), row 2 lies alone beside structure (-1) and unassigned points."""
    from ingest.objects import _contact_share

    row = np.column_stack([np.arange(10) * 0.1, np.zeros(10), np.zeros(10)])
    xyz = np.vstack([row, row + [1.0, 0, 0], row + [5.0, 0, 0], [[5.95, 0, 0], [4.9, 0, 0]]])
    labels = np.r_[np.repeat([0, 1, 2], 10), -1, -1]
    share = _contact_share(xyz, labels, 3, 0.15)
    assert share == pytest.approx([0.1, 0.1, 0.0])       # one end point each; row 2 touches none
    assert _contact_share(xyz, labels, 3, 0.05) == pytest.approx([0, 0, 0])
    assert _contact_share(xyz, np.full(len(xyz), -1), 3, 0.15) == pytest.approx([0, 0, 0])



def _flat_regions(parts, colours):
    """Hand-made superpoints: each part (x0, x1, y0, y1) a flat grid of 3 cm voxels at z = 0,
    normals up, in its colour; voxels within 4.5 cm touch. Returns the superpoints and the
    one-region-per-part membership."""
    from ingest.superpoints import Superpoints

    grids = [_grid((x0, y0, 0), (x1 - 1e-6, y1 - 1e-6, 0)) for x0, x1, y0, y1 in parts]
    xyz = np.concatenate(grids)
    lab = np.repeat(np.arange(len(parts)), [len(g) for g in grids])
    rgb = np.concatenate([np.tile(np.asarray(c) / 255.0, (len(g), 1))
                          for c, g in zip(colours, grids)])
    pairs = cKDTree(xyz).query_pairs(0.045, output_type="ndarray")
    adj = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                        shape=(len(xyz), len(xyz)))
    adj = ((adj + adj.T) > 0).astype(np.float64).tocsr()
    one = sp.coo_matrix((np.ones(len(xyz)), (lab, np.arange(len(xyz))))).tocsr()
    sps = Superpoints(labels=lab, count=len(parts), voxel_of_point=np.arange(len(xyz)),
                      voxel_xyz=xyz, voxel_rgb=rgb, voxel_normals=np.tile([0.0, 0, 1], (len(xyz), 1)),
                      voxel_labels=lab, adjacency=adj, contacts=(one @ adj @ one.T).tocsr())
    return sps, sp.identity(len(parts), format="csr")


OFF = ObjectConfig(color_waive_contact=0, weak_contact_share=0)   # the affinity before both


def test_colour_waived_only_along_a_dominant_contact():
    """By hand: the two halves of one flat top, 0.6 x 0.6 m each, shaded differently (colour
    distance 0.37: colour term exp(-(0.37 / 0.3)^2) = 0.22) touch along their whole shared
    edge, the only contact either has: the colour term is waived and they score 1 (shape 1, a
    flat junction). A strip of the second colour (1.0 x 0.09 m) touching the first half only
    at its 9 cm end, and lying along a third region over its whole length, has under a tenth of
    its contacts with the first half (8 of 108): it keeps the colour term (and, both regions
    being over `min_points`, the weak-contact scaling)."""
    from ingest.objects import GeometricAffinity

    a, b, c = (180, 80, 60), (100, 40, 30), (40, 60, 200)
    colour = np.exp(-(np.linalg.norm(np.subtract(a, b) / 255.0) / 0.3) ** 2)
    assert colour == pytest.approx(0.22, abs=0.01)
    sps, member = _flat_regions([(0, 0.6, 0, 0.6), (0.6, 1.2, 0, 0.6)], [a, b])
    edge = np.array([[0, 1]])
    assert GeometricAffinity(sps, OFF)(edge, member) == pytest.approx([colour], abs=1e-3)
    assert GeometricAffinity(sps, ObjectConfig())(edge, member) == pytest.approx([1.0])
    sps, member = _flat_regions([(0, 0.6, 0, 0.6), (0.6, 1.6, 0, 0.09),
                                 (0.6, 1.6, 0.09, 0.6)], [a, b, c])
    strip = GeometricAffinity(sps, ObjectConfig())(edge, member)
    kept = GeometricAffinity(sps, ObjectConfig(color_waive_contact=0))(edge, member)
    assert strip == pytest.approx(kept) and strip < colour
    assert strip < 0.5                               # below the last merge threshold


def test_large_regions_touching_along_a_small_share_are_damped():
    """By hand, one colour throughout, every junction flat (shape 1): a 0.66 x 0.6 m region and
    a 1.2 x 0.3 m one (fewer voxels) beside it meet along 9 cm only (three voxel rows), while the second lies
    along two other regions over its whole 1.2 m: their contact is 3.7 % of the second's
    contacts (9 of 245), so their affinity is scaled to 0.37, under the last merge threshold.
    The halves of one top (the whole edge shared) keep 1, and so does a piece under
    `min_points` (a 0.9 x 0.09 m strip, 90 points) touching as little (8 of 96: fragments
    still join)."""
    from ingest.objects import GeometricAffinity

    grey = (128, 128, 128)
    edge = np.array([[0, 1]])
    sps, member = _flat_regions([(-0.06, 0.6, 0, 0.6), (0.6, 1.8, 0.51, 0.81),
                                 (0.6, 1.8, 0.81, 1.11), (0.6, 1.8, 0.21, 0.51)], [grey] * 4)
    assert GeometricAffinity(sps, OFF)(edge, member) == pytest.approx([1.0])
    damped = GeometricAffinity(sps, ObjectConfig())(edge, member)[0]
    c = sps.contacts.toarray()
    share = c[0, 1] / (c[1].sum() - c[1, 1])
    assert share == pytest.approx(9 / 245) and damped == pytest.approx(share / 0.1)
    sps, member = _flat_regions([(0, 0.6, 0, 0.6), (0.6, 1.2, 0, 0.6)], [grey] * 2)
    assert GeometricAffinity(sps, ObjectConfig())(edge, member) == pytest.approx([1.0])
    sps, member = _flat_regions([(0, 0.6, 0, 0.6), (0.6, 1.5, 0.51, 0.6),
                                 (0.6, 1.5, 0.6, 1.11)], [grey] * 3)
    assert np.bincount(sps.labels)[1] == 90 < ObjectConfig().min_points
    assert GeometricAffinity(sps, ObjectConfig())(edge, member) == pytest.approx([1.0])


def test_parts_meeting_at_a_narrow_neck_and_unlike_there_are_cut():
    """By hand (the weak-contact layout above): a 0.66 x 0.6 m top and a 1.2 x 0.3 m piece in
    one object meet along 9 cm, 3.7 % of the piece's contacts (9 of 245; the piece lies along
    two other objects' regions over its whole length). In another colour (plain affinity 0.02,
    under `merge_end`) it is cut off and keeps the object's score; in the top's colour (plain
    affinity 1: an armrest) it stays. Two parts of one region that do not touch at all are two
    objects; with the rule switched off nothing is cut."""
    from ingest.objects import GeometricAffinity, split_necks

    grey, red = (128, 128, 128), (200, 40, 30)
    parts = [(-0.06, 0.6, 0, 0.6), (0.6, 1.8, 0.51, 0.81), (0.6, 1.8, 0.81, 1.11),
             (0.6, 1.8, 0.21, 0.51)]
    region, score = np.array([0, 0, 1, 2]), np.array([0.8, 0.6, 0.6])
    for colour, cut in [(red, True), (grey, False)]:
        sps, _ = _flat_regions(parts, [grey, colour, grey, grey])
        cfg = ObjectConfig()
        out, out_score = split_necks(sps, region, score, GeometricAffinity(sps, cfg), cfg)
        assert (out[0] != out[1]) == cut and list(out[2:]) == [1, 2]
        assert out_score[out[1]] == 0.8
        off = ObjectConfig(neck_split=False)
        assert list(split_necks(sps, region, score, GeometricAffinity(sps, off), off)[0]) == \
            list(region)
    sps, _ = _flat_regions([(0, 0.6, 0, 0.6), (0.9, 1.5, 0, 0.6)], [grey] * 2)
    cfg = ObjectConfig()
    out, _ = split_necks(sps, np.array([0, 0]), np.array([0.5]), GeometricAffinity(sps, cfg), cfg)
    assert out[0] != out[1]


def test_neck_is_found_by_the_sparse_eigensolver_as_by_the_dense_one(monkeypatch):
    """By hand: two 16 x 16 grids of superpoints (480 contacts inside each, one point and one
    voxel per superpoint, each also touching structure once) joined by a single contact: 512
    superpoints, over `DENSE_FIEDLER_MAX`, so the sparse eigensolver orders the sweep. The
    lowest-share cut is that contact: share 1 / (256 + 1) under `weak_contact_share`, and each
    side is one whole grid. The dense solver (bound raised) cuts the same."""
    import ingest.objects as objects

    k = 16
    idx = np.arange(k * k).reshape(k, k)
    grid = np.r_[np.c_[idx[:, :-1].ravel(), idx[:, 1:].ravel()],
                 np.c_[idx[:-1].ravel(), idx[1:].ravel()]]
    n = k * k
    e = np.r_[grid, grid + n, [[n - 1, n]]]
    w = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(2 * n, 2 * n))
    w = (w + w.T).tocsr()
    assert len(grid) == 480 and w.shape[0] > objects.DENSE_FIEDLER_MAX
    ones = np.ones(2 * n)
    total = np.asarray(w.sum(axis=1)).ravel() + 1
    sides = []
    for bound in (objects.DENSE_FIEDLER_MAX, 10 ** 6):
        monkeypatch.setattr(objects, "DENSE_FIEDLER_MAX", bound)
        side = objects._neck(w, ones, ones, total, ObjectConfig())
        assert side is not None
        assert len(set(side[:n])) == 1 and len(set(side[n:])) == 1 and side[0] != side[n]
        sides.append(side[0] == side)
    assert (sides[0] == sides[1]).all()
