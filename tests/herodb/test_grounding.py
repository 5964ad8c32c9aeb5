"""Room-then-object grounding with the real MiniLM text embedder over labels and captions."""
from __future__ import annotations

import numpy as np
import pytest

import herodb
from factories import small_house
from herodb.embed import DEFAULT_TEXT_EMBEDDER, load_embedder
from herodb.model import EmbeddingSet, Object, Room


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    g = small_house()
    # a second table, in the bedroom, so "table" alone is ambiguous across rooms
    g.objects.append(Object(24, 11, 2, [7.0, 2.5, 0.4], [6.8, 2.3, 0.0], [7.2, 2.7, 0.8],
                            "table", caption="a bedside table", n_points=60))
    # a wall segment in the bedroom, right where the wardrobe-like query words point
    g.objects.append(Object(25, 11, 2, [7.5, 3.0, 1.2], [7.4, 2.0, 0.0], [7.6, 4.0, 2.5],
                            "wall", caption="a wall", n_points=300))
    embedder = load_embedder(DEFAULT_TEXT_EMBEDDER)
    nodes = [(r.id, " ".join(x for x in (r.label, r.caption) if x)) for r in g.rooms]
    nodes += [(o.id, " ".join(x for x in (o.label, o.caption) if x)) for o in g.objects]
    g.embeddings = [EmbeddingSet(embedder.model_id, np.array([n for n, _ in nodes]),
                                 embedder.embed_text([t for _, t in nodes]))]
    db = herodb.open(tmp_path_factory.mktemp("g") / "db")
    db.write_scene("house", g)
    yield db.scene("house")
    db.close()


def test_text_query_is_embedded_in_the_scene_space(scene):
    hits = scene.search("a place to sleep", layer="room", k=2)
    assert hits["node_id"].to_pylist()[0] == 11


def test_ground_rooms_first_then_objects(scene):
    r = scene.ground("find the table in the bedroom")
    assert r.target == "table" and r.room_phrase == "bedroom"
    assert r.rooms[0].room_id == 11
    assert r.objects[0].object_id == 24          # the bedroom's table, not the kitchen's
    r = scene.ground("find the table in the kitchen")
    assert r.rooms[0].room_id == 10 and r.objects[0].object_id == 21
    scores = [o.score for o in r.objects]
    assert scores == sorted(scores, reverse=True)


def test_ground_without_room_phrase_searches_all_objects(scene):
    r = scene.ground("go to the refrigerator")
    assert r.room_phrase is None and r.rooms == []
    assert r.objects[0].label == "refrigerator"


def test_plan_to_a_text_goal(scene):
    path = scene.plan_path((0.5, 1.5, 0.0), "the bed in the bedroom")
    assert path.reachable and path.node_ids[-1] in (36, 37)
    assert [i.label for i in path.interactions] == ["carton"]


def test_hybrid_search(scene):
    hits = scene.search("bedside table", mode="hybrid", layer="object", k=3)
    assert hits["node_id"].to_pylist()[0] == 24


def test_ground_never_returns_structure_unless_asked(scene):
    from herodb.grounding import asks_for_structure

    for text in ("find the wall", "the bedroom wall", "go to the stairs"):
        assert asks_for_structure(scene.ground(text).target)
    assert not asks_for_structure("wallet") and not asks_for_structure("table")
    # a query that only resembles structure: the wall segment would be the best match
    r = scene.ground("find the plaster surface in the bedroom", k_objects=10)
    assert r.objects and all(o.label != "wall" for o in r.objects)
    assert scene.search("plaster surface", layer="object", k=1)["label"].to_pylist() == ["wall"]
    r = scene.ground("find the wall in the bedroom")
    assert r.objects[0].object_id == 25


def test_grounding_reads_each_version_once_and_hands_out_copies(scene):
    """The objects grounding ranks are read once per committed version: a result a caller
    changes does not change the next one, and a new version (an object moved) is seen."""
    first = scene.ground("find the table in the bedroom").objects[0]
    assert first.object_id == 24 and first.centroid == [7.0, 2.5, 0.4]
    first.centroid[0] = -99.0
    assert scene.ground("find the table in the bedroom").objects[0].centroid[0] == 7.0
    db = scene.db
    version = db.update("house", [{"op": "move_object", "object_id": 24,
                                   "centroid": [7.0, 3.0, 0.4]}])
    moved = db.scene("house", version).ground("find the table in the bedroom").objects[0]
    assert moved.object_id == 24 and moved.centroid == [7.0, 3.0, 0.4]
    assert scene.ground("find the table in the bedroom").objects[0].centroid == [7.0, 2.5, 0.4]


def test_rooms_sharing_a_label_match_alike(tmp_path):
    """Two bedrooms whose views read differently: "the shelf in the bedroom" is the shelf of
    either bedroom, not the bed of the one whose vector happens to match "bedroom" better; a
    room labelled with the phrase itself matches fully."""
    g = small_house()
    g.rooms.append(Room(12, 2, [[8, 0], [12, 0], [12, 3], [8, 3]], label="bedroom",
                        caption="a room with a desk, a shelf of folders and a computer"))
    g.objects.append(Object(26, 12, 2, [11.0, 2.5, 0.9], [10.6, 2.3, 0.0], [11.4, 2.7, 1.8],
                            "shelf", caption="a shelf", n_points=60))
    embedder = load_embedder(DEFAULT_TEXT_EMBEDDER)
    nodes = [(r.id, " ".join(x for x in (r.label, r.caption) if x)) for r in g.rooms]
    nodes += [(o.id, " ".join(x for x in (o.label, o.caption) if x)) for o in g.objects]
    g.embeddings = [EmbeddingSet(embedder.model_id, np.array([n for n, _ in nodes]),
                                 embedder.embed_text([t for _, t in nodes]))]
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", g)
        scene = db.scene("house")
        vec = scene.similarity("bedroom", [11, 12])
        assert vec[11] > vec[12] + 0.05                    # the views differ
        r = scene.ground("find the shelf in the bedroom")
        assert {h.room_id for h in r.rooms[:2]} == {11, 12} and r.rooms[0].score == 1.0
        assert r.rooms[1].score == 1.0 and r.objects[0].object_id == 26
        # a phrase no label spells out falls back to the rooms' vectors
        r = scene.ground("find the shelf in the sleeping room")
        assert r.rooms[0].score < 1.0


def test_grounding_a_warm_version_reads_no_table(scene, monkeypatch):
    """Once a version has been grounded in, what grounding needs of it (its objects, how many
    rooms it has) is kept: a further call reads no store table (a query per call cost more
    than the vector search)."""
    text = "find the table in the bedroom"
    expected = scene.ground(text)

    def no_reads(self, name):
        raise AssertionError(f"read table {name!r} again")
    monkeypatch.setattr(type(scene), "table", no_reads)
    again = scene.ground(text)
    assert [r.room_id for r in again.rooms] == [r.room_id for r in expected.rooms]
    assert [o.object_id for o in again.objects] == [o.object_id for o in expected.objects]
