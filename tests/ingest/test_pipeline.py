import json

import numpy as np
import pytest

import herodb
from herodb.errors import InvalidArgument
from ingest.api import build, ingest
from ingest.pipeline import STAGES


def test_graph_has_unique_ids_and_consistent_layers(house_result):
    result, src = house_result
    g = result.graph
    ids = [x.id for layer in (g.buildings, g.floors, g.rooms, g.objects, g.navnodes) for x in layer]
    ids += [f.id for f in g.frames]
    assert len(ids) == len(set(ids))
    room_ids = {r.id for r in g.rooms}
    assert all(o.room_id in room_ids for o in g.objects if o.room_id is not None)
    assert sum(o.room_id is not None for o in g.objects) >= 0.8 * len(g.objects)
    kinds = {e.kind for e in g.edges}
    assert {"nav", "interacts", "adjacent"} <= kinds
    # the rooms a doorway joins are adjacent
    assert sum(e.kind == "adjacent" for e in g.edges) >= len(g.rooms) - 1
    for n in g.navnodes:
        if n.kind == "interactive":
            assert next(o for o in g.objects if o.id == n.object_id).movable
    assert len(g.frames) > 0 and all(0 <= f.visibility_weight <= 1 for f in g.frames)
    s = g.stats
    assert s["counts"]["rooms"] == len(g.rooms) and s["counts"]["interactive_nodes"] > 0
    assert set(s["timings_s"]) == set(STAGES)
    assert s["oracle_labels"] is True and s["verifier"] == "text"
    assert s["verifier_calls"] == sum(n.update.verifier_calls for n in result.navigation if n.update)
    assert s["mask_provider"] and s["source_frames"] == len(src)
    assert g.params["floors"]["bin_size"] == 0.01


def test_rooms_are_captioned_from_their_objects(house_result):
    result, src = house_result
    house = src.ground_truth()
    g = result.graph
    assert all(r.caption for r in g.rooms)
    bedroom = [r for r in g.rooms if r.caption and " a bed" in r.caption]
    assert bedroom and all(r.label == "bedroom" for r in bedroom)
    # the room type guessed from contents agrees with ground truth for most rooms
    from ingest.rooms import match_rooms
    right = 0
    for room in g.rooms:
        iou = match_rooms([room.polygon], [r.polygon for r in house.rooms])
        right += room.label == house.rooms[int(np.argmax(iou))].type
    assert right >= len(g.rooms) // 2


def test_ingest_a_point_cloud_file_into_a_database(tmp_path, shared_data):
    vert = np.load(shared_data / "scannet-scene0000_00" / "scene0000_00_vert_all.npy")
    path = tmp_path / "room.npy"
    np.save(path, vert[::3].astype(np.float64))
    calls = []
    with herodb.open(tmp_path / "db") as db:
        version = ingest(db, path, "room", config={"embed": {"embedder": "none"}},
                         progress=lambda *a: calls.append(a))
        assert version == 1
        scene = db.scene("room")
        counts = scene.counts()
        assert counts["floors"] == 1 and counts["rooms"] == 1 and counts["objects"] > 5
        assert scene.stats["object_affinity"].startswith("geometry")
        assert scene.stats["oracle_labels"] is False
        assert ingest(db, path, "room", config={"embed": {"embedder": "none"}}) == 2
    stages = [c[0] for c in calls]
    assert [s for i, s in enumerate(stages) if s not in stages[:i]] == list(STAGES)
    assert all(0 <= done <= total for _, done, total, _ in calls)


def test_bad_sources_and_configs_are_refused_before_anything_is_written(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        with pytest.raises(InvalidArgument):
            ingest(db, tmp_path / "nothing-here", "x")
        with pytest.raises(InvalidArgument, match="config"):
            ingest(db, tmp_path, "x", config=3)
        assert db.scenes() == []


def test_an_image_tower_embeds_rooms_by_visibility_purified_views(house_result, tmp_path):
    from ingest.config import IngestConfig
    from ingest.pipeline import _embeddings, _room_semantics

    class Colours:
        model_id, dim, has_image_tower = "test:colour-histogram", 8, True

        def embed_images(self, images):
            hists = [np.histogramdd(im.reshape(-1, 3) // 128, bins=(2, 2, 2), range=[(0, 2)] * 3)[0].ravel()
                     for im in images]
            v = np.array(hists, np.float32) + 1e-3
            return v / np.linalg.norm(v, axis=1, keepdims=True)

        def embed_text(self, texts):
            v = np.array([[len(t) % (i + 2) + 1 for i in range(8)] for t in texts], np.float32)
            return v / np.linalg.norm(v, axis=1, keepdims=True)

    result, _ = house_result
    rooms = [r for layout in result.layouts for r in layout.rooms]
    emb = Colours()
    before = [(r.label, r.caption) for r in rooms]
    _room_semantics(result.cloud, result.floors, result.layouts, rooms, result.objects,
                    result.object_rooms, IngestConfig(), emb)
    with_views = set(result.room_views.room_of_view[result.room_views.room_of_view >= 0].tolist())
    assert {i for i, r in enumerate(rooms) if r.embedding is not None} == with_views
    assert all(r.label in IngestConfig().rooms.vocabulary for r in rooms if r.embedding is not None)
    (space,) = _embeddings(rooms, [r.id for r in result.graph.rooms], result.objects.objects,
                           [o.id for o in result.graph.objects], result.graph, emb)
    assert space.model_id == emb.model_id and space.vectors.shape[1] == 8
    assert np.allclose(np.linalg.norm(space.vectors, axis=1), 1, atol=1e-5)
    assert set(space.node_ids.tolist()) <= {r.id for r in result.graph.rooms}
    for r, (label, text) in zip(rooms, before):      # leave the shared fixture as it was
        r.embedding, r.label, r.caption = None, label, text


def test_seven_scenes_kitchen(shared_data, tmp_path):
    import networkx as nx

    from ingest.render import render_result

    from ingest.sources import open_source

    result = build(open_source(shared_data / "7scenes-redkitchen", stride=10),
                   config={"embed": {"embedder": "none"}})
    g = result.graph
    assert len(g.floors) == 1 and 1 <= len(g.rooms) <= 2      # one kitchen, seen in part
    assert 5 < sum(r.area for r in g.rooms) < 40 and len(g.objects) > 10
    nav = nx.Graph((e.src, e.dst) for e in g.edges if e.kind in ("nav", "interacts"))
    assert nav.number_of_nodes() >= 3 and nx.is_connected(nav)
    # the hand-held camera rides 1.2-1.8 m above the floor found
    cams = result.cloud.camera_positions[:, 2] - g.floors[0].z_floor
    assert 1.2 < np.median(cams) < 1.8
    assert render_result(result, tmp_path / "kitchen.png").stat().st_size > 10_000


def test_floor_maps_keep_the_static_layer_so_a_box_by_a_wall_comes_and_goes(house_result, tmp_path):
    g = house_result[0].graph
    for fm in g.floor_maps:
        assert fm.static is not None and fm.static.shape == fm.occupancy.shape
        assert (fm.occupancy[fm.static] == 1).all() and not (fm.navigable & fm.static).any()
    fm = g.floor_maps[0]
    # a navigable cell right next to the wall band: a 0.3 m box there reaches into the band
    near = np.argwhere(fm.navigable & np.roll(fm.static, 3, axis=0))[0]
    x, y = (fm.origin[0] + (near[1] + 0.5) * fm.resolution, fm.origin[1] + (near[0] + 0.5) * fm.resolution)
    z = next(f.z_floor for f in g.floors if f.id == fm.floor_id)
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("h", g)
        before = db.scene("h").floor_map(fm.floor_id)
        db.update("h", [{"op": "add_object", "label": "box", "bbox_min": [x - 0.15, y - 0.3, z],
                         "bbox_max": [x + 0.15, y + 0.02, z + 0.4], "floor_id": fm.floor_id}])
        box = max(o["object_id"] for o in db.scene("h").table("objects").to_pylist() if o["label"] == "box")
        assert db.scene("h").floor_map(fm.floor_id).navigable.sum() < before.navigable.sum()
        db.update("h", [{"op": "remove_object", "object_id": box}])
        after = db.scene("h").floor_map(fm.floor_id)
        assert np.array_equal(after.navigable, before.navigable)
        assert np.array_equal(after.occupancy, before.occupancy)
