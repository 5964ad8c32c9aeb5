"""The floor-map morphology of a footprint change runs on a window around the footprints
(`herodb.updates.World._footprint_change`): it must give exactly what the same rule gives on
the whole raster, and drop exactly the nav edges a whole-raster check drops."""
from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy import ndimage

from factories import small_house
from herodb.updates import World, blocked_regions, parse_ops
from planner.traversability import line_of_sight


def whole_raster(world: World, fm, old, new) -> tuple[np.ndarray, np.ndarray]:
    """The footprint rule of docs/store.md on the whole raster (the reference)."""
    robot = world._robot(fm)
    occ, nav = fm.occupancy.copy(), fm.navigable.copy()
    if old is not None:
        freed = world._cells(fm, *old)
        zone = ndimage.binary_dilation(freed, robot)
        if fm.static is None:
            occ[freed] = 0
            clear = (occ == 0) & ~ndimage.binary_dilation(occ == 1, robot)
        else:
            occ[freed & ~fm.static] = 0
            objects = (occ == 1) & ~fm.static
            clear = (occ == 0) & ~fm.static & ~ndimage.binary_dilation(objects, robot)
        nav[zone] |= clear[zone]
    if new is not None:
        taken = world._cells(fm, *new)
        occ[taken] = 1
        nav[ndimage.binary_dilation(taken, robot)] = False
    return occ, nav


def blocked_edges(g, before: np.ndarray, fm) -> set[tuple[int, int]]:
    nodes = {n.id: n for n in g.navnodes if n.floor_id == fm.floor_id}
    out = set()
    for e in g.edges:
        if e.kind == "nav" and e.src in nodes and e.dst in nodes:
            a = np.array([nodes[e.src].x, nodes[e.src].y])
            b = np.array([nodes[e.dst].x, nodes[e.dst].y])
            if line_of_sight(a, b, before, fm.resolution, fm.origin) and not line_of_sight(
                    a, b, fm.navigable, fm.resolution, fm.origin):
                out.add((e.src, e.dst))
    return out


@pytest.mark.parametrize("static", [False, True])
def test_windowed_footprint_change_equals_the_whole_raster_rule(static):
    rng = np.random.default_rng(3)
    base = small_house()
    fm0 = base.floor_maps[0]
    if static:                   # walls as structure; a few object cells off it
        fm0.static = fm0.occupancy == 1
        fm0.occupancy = fm0.occupancy.copy()
        fm0.occupancy[10:14, 30:60] = 1
    for trial in range(40):
        g = copy.deepcopy(base)
        world = World(g, {}, None)
        fm = world.floor_map(2)
        h, w = fm.occupancy.shape
        size = rng.uniform(0.05, 1.2, 2)
        def box():
            lo = rng.uniform([-0.5, -0.5], [w * fm.resolution, h * fm.resolution])
            return np.array([*lo, 0.0]), np.array([*(lo + size), 0.5])
        old = box() if trial % 4 != 1 else None
        new = box() if trial % 4 != 2 else None
        if trial % 7 == 0:        # a footprint that covers no cell centre
            lo = np.array([0.3 * fm.resolution] * 2 + [0.0])
            new = (lo, lo + np.array([0.1 * fm.resolution] * 2 + [0.5]))
        before = fm.navigable.copy()
        want_occ, want_nav = whole_raster(world, fm, old, new)
        edges_before = {(e.src, e.dst) for e in g.edges}
        world._footprint_change(2, old, new)
        assert (fm.occupancy == want_occ).all(), trial
        assert (fm.navigable == want_nav).all(), trial
        dropped = edges_before - {(e.src, e.dst) for e in g.edges}
        reference = copy.deepcopy(base)
        ref_fm = next(f for f in reference.floor_maps if f.floor_id == 2)
        ref_fm.navigable = want_nav
        assert dropped == blocked_edges(reference, before, ref_fm), trial
        assert not blocked_regions(world.params)


def test_a_move_through_parse_ops_keeps_the_rule():
    g = small_house()
    world = World(g, {}, None)
    fm = world.floor_map(2)
    o = next(o for o in g.objects if o.id == 21)
    old = (np.asarray(o.bbox_min, float), np.asarray(o.bbox_max, float))
    shift = np.array([6.0, 0.8, 0.4]) - np.asarray(o.centroid, float)
    want_occ, want_nav = whole_raster(world, fm, old, (old[0] + shift, old[1] + shift))
    for op in parse_ops([{"op": "move_object", "object_id": 21, "centroid": [6.0, 0.8, 0.4]}]):
        world.apply(op)
    assert (fm.occupancy == want_occ).all() and (fm.navigable == want_nav).all()


def test_a_wall_just_outside_the_robot_radius_of_a_freed_footprint_still_counts():
    """Freed cells within the robot radius of a wall stay blocked, where the wall is farther
    than the radius from the footprint (the window must reach twice the radius)."""
    g = small_house()
    world = World(g, {}, None)
    fm = world.floor_map(2)
    res, robot = fm.resolution, world._robot(fm)
    k = robot.shape[0] // 2                     # 4 cells at 0.05 m and a 0.2 m radius
    occ = np.zeros_like(fm.occupancy)
    occ[40:50, 80:90] = 1                       # the object
    occ[:, 90 + 2 * k - 1] = 1                  # a wall 2k cells from its edge
    fm.occupancy = occ
    fm.navigable = (occ == 0) & ~ndimage.binary_dilation(occ == 1, robot)
    lo, hi = np.array([80 * res + 0.01, 40 * res + 0.01, 0]), np.array([90 * res - 0.01,
                                                                       50 * res - 0.01, 0.5])
    assert world._cells(fm, lo, hi).sum() == 100
    want_occ, want_nav = whole_raster(world, fm, (lo, hi), None)
    world._footprint_change(2, (lo, hi), None)
    assert (fm.occupancy == want_occ).all() and (fm.navigable == want_nav).all()
    assert not fm.navigable[45, 90 + k - 1]     # within the radius of the wall
