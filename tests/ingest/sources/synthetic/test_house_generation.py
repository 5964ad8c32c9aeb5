"""Procedural houses: room counts, plan validity, reachability, scenario modes, determinism."""
from __future__ import annotations

import json

import networkx as nx
import numpy as np
import pytest
from scipy import ndimage

from herodb.errors import InvalidArgument, NotFound
from ingest.sources.synthetic import (connectivity, export_ground_truth, free_space, generate_house,
                                      load, save)
from ingest.sources.synthetic.categories import LOOKALIKES, OBSTACLES
from ingest.sources.synthetic.ground_truth import AGENT_RADIUS, decode_mask
from ingest.sources.synthetic.raster import Grid

SEEDS = range(6)


def _room_component(house, labels, room):
    g = Grid(free_space(house, room.floor).origin, 0.05, labels.shape)
    vals = labels[g.span(room.bounds)]
    vals = vals[vals > 0]
    return int(np.bincount(vals).argmax()) if vals.size else 0


def _single_floor_components(house, moved):
    """Component of each room, straight from scipy.ndimage.label on the free-space raster."""
    labels, _ = ndimage.label(free_space(house, 0, moved).mask)
    return {r.id: _room_component(house, labels, r) for r in house.rooms}


@pytest.mark.parametrize("seed", SEEDS)
def test_room_count_in_range_and_plan_partitions_footprint(seed):
    house = generate_house(seed, rooms=(3, 10))
    assert 3 <= len(house.rooms) <= 10
    x0, y0, x1, y1 = house.footprint
    cells = [r.cell for r in house.rooms]
    assert sum((c[2] - c[0]) * (c[3] - c[1]) for c in cells) == pytest.approx((x1 - x0) * (y1 - y0))
    for i, a in enumerate(cells):            # cells do not overlap
        for b in cells[i + 1:]:
            assert min(a[2], b[2]) - max(a[0], b[0]) <= 1e-6 or min(a[3], b[3]) - max(a[1], b[1]) <= 1e-6
    assert 0.1 <= house.wall_thickness <= 0.15
    assert 2.6 <= house.floors[0].ceiling - house.floors[0].z <= 2.8
    assert all(0.8 <= d.width <= 1.0 for d in house.doors)
    g = nx.MultiGraph()
    g.add_nodes_from(r.id for r in house.rooms)
    g.add_edges_from(d.rooms for d in house.doors)
    assert nx.is_connected(g)                # doorways join every room


@pytest.mark.parametrize("rooms", [3, 5, 8, 10])
def test_exact_room_count(rooms):
    assert len(generate_house(11, rooms=rooms).rooms) == rooms


def test_room_types_and_furniture_per_type():
    house = generate_house(2, rooms=9)
    types = {r.type for r in house.rooms}
    assert {"living room", "kitchen", "bedroom", "bathroom", "hallway"} <= types
    for r in house.rooms:
        labels = {o.label for o in house.objects if o.room_id == r.id and not hasattr(o, "role")}
        need = {"bedroom": "bed", "bathroom": "toilet", "kitchen": "refrigerator", "living room": "sofa"}
        if r.type in need:
            assert need[r.type] in labels, (r.name, labels)


@pytest.mark.parametrize("seed", SEEDS)
def test_furniture_inside_rooms_and_not_overlapping(seed):
    house = generate_house(seed)
    furniture = [o for o in house.objects if not hasattr(o, "role")]
    for o in furniture:
        x0, y0, x1, y1 = house.room(o.room_id).bounds
        assert x0 - 1e-6 <= o.bbox_min[0] < o.bbox_max[0] <= x1 + 1e-6
        assert y0 - 1e-6 <= o.bbox_min[1] < o.bbox_max[1] <= y1 + 1e-6
    for i, a in enumerate(furniture):
        for b in furniture[i + 1:]:
            if "tv" in (a.label, b.label):
                continue                      # the tv stands on its stand
            overlap = [min(a.bbox_max[k], b.bbox_max[k]) - max(a.bbox_min[k], b.bbox_min[k]) for k in (0, 1)]
            assert min(overlap) <= 1e-6, (a.label, b.label)
    assert [o.instance_id for o in house.objects] == list(range(1, len(house.objects) + 1))


@pytest.mark.parametrize("mode", ["non-blocking", "blocking", "mixed"])
@pytest.mark.parametrize("seed", SEEDS)
def test_every_room_reachable_once_obstacles_are_moved(mode, seed):
    house = generate_house(seed, mode=mode)
    comps = _single_floor_components(house, "all")
    assert 0 not in comps.values()
    assert len(set(comps.values())) == 1


@pytest.mark.parametrize("seed", SEEDS)
def test_non_blocking_keeps_free_space_connected(seed):
    house = generate_house(seed, mode="non-blocking")
    assert 2 <= len(house.movable_obstacles) <= 5
    assert {o.role for o in house.movable_obstacles} == {"shortcut"}
    comps = _single_floor_components(house, "none")
    assert 0 not in comps.values() and len(set(comps.values())) == 1
    # each obstacle does obstruct its doorway: the doorway's two sides only meet by a detour
    for o in house.movable_obstacles:
        door = house.doors[o.door_id]
        fs = free_space(house, 0, "none")
        r, c = fs.cell(*door.center)
        assert not fs.mask[r - 2:r + 3, c - 2:c + 3].any()


@pytest.mark.parametrize("seed", SEEDS)
def test_blocking_really_disconnects_until_moved(seed):
    house = generate_house(seed, mode="blocking")
    assert {o.role for o in house.movable_obstacles} == {"only-way"}
    comps = _single_floor_components(house, "none")
    assert len(set(comps.values())) > 1
    # each obstacle alone cuts a region off: moving all the others is not enough
    ids = [o.instance_id for o in house.movable_obstacles]
    for keep in ids:
        comps = _single_floor_components(house, [i for i in ids if i != keep])
        assert len(set(comps.values())) > 1


@pytest.mark.parametrize("seed", SEEDS)
def test_mixed_has_both_kinds(seed):
    house = generate_house(seed, mode="mixed")
    assert {o.role for o in house.movable_obstacles} == {"shortcut", "only-way"}
    assert len(set(_single_floor_components(house, "none").values())) > 1


@pytest.mark.parametrize("k", [2, 3, 5])
def test_obstacle_count_kinds_and_lookalikes(k):
    house = generate_house(4, mode="non-blocking", obstacles=k, lookalikes=1)
    movable = house.movable_obstacles
    assert len(movable) == k
    assert all(o.label in OBSTACLES for o in movable)
    fixed = [o for o in house.obstacles if not o.movable]
    assert len(fixed) == 1 and fixed[0].label in LOOKALIKES and fixed[0].role == "lookalike"
    with pytest.raises(InvalidArgument):          # a fixed look-alike cannot be moved
        free_space(house, 0, [fixed[0].instance_id])
    with pytest.raises(NotFound):
        free_space(house, 0, [10_000])


@pytest.mark.parametrize("floors", [2, 3])
def test_multi_floor_stairs_connect_floors(floors):
    house = generate_house(5, rooms=(3, 6), floors=floors, mode="blocking")
    assert len(house.floors) == floors and len(house.stairs) == floors - 1
    for level in range(floors):
        assert 3 <= len(house.rooms_on(level)) <= 6
    moved = connectivity(house, "all")
    comps = {moved.room_component(house, r.id) for r in house.rooms}
    assert 0 not in comps and len(comps) == 1
    # without the stairs the floors would be apart: the flight's ends lie on different floors
    for s in house.stairs:
        lo = free_space(house, s.floor_from, "all")
        hi = free_space(house, s.floor_to, "all")
        assert lo.is_free(*s.bottom[:2]) and hi.is_free(*s.top[:2])
        assert not hi.is_free(*((np.array(s.footprint[:2]) + s.footprint[2:]) / 2))  # the opening
        assert s.top[2] - s.bottom[2] == pytest.approx(s.steps * s.rise)
    as_is = connectivity(house, "none")
    assert len({as_is.room_component(house, r.id) for r in house.rooms}) > 1


def test_deterministic_by_seed():
    a, b = generate_house(21, mode="mixed"), generate_house(21, mode="mixed")
    assert a.to_dict() == b.to_dict()
    assert generate_house(22, mode="mixed").to_dict() != a.to_dict()


def test_bad_arguments_are_named():
    for kwargs, field in [({"rooms": 11}, "rooms"), ({"rooms": (2, 5)}, "rooms"), ({"floors": 4}, "floors"),
                          ({"mode": "chaos"}, "mode"), ({"obstacles": 9}, "obstacles"),
                          ({"mode": "mixed", "obstacles": 1}, "obstacles")]:
        with pytest.raises(InvalidArgument) as err:
            generate_house(1, **kwargs)
        assert err.value.field == field


def test_export_save_and_load_round_trip(tmp_path):
    house = generate_house(8, floors=2, rooms=4)
    gt = export_ground_truth(house)
    json.dumps(gt)                                  # JSON-able
    assert {r["type"] for r in gt["rooms"]} == {r.type for r in house.rooms}
    raster = next(r for r in gt["free_space"] if r["floor"] == 1 and r["moved"] == "all")
    assert np.array_equal(decode_mask(raster["mask"]), free_space(house, 1, "all").mask)
    assert raster["radius"] == AGENT_RADIUS
    assert len(gt["obstacles"]) == len(house.obstacles)
    save(house, tmp_path / "h")
    assert load(tmp_path / "h").to_dict() == house.to_dict()
    with pytest.raises(InvalidArgument):
        load(tmp_path)
