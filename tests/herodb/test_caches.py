"""What is derived from a committed version is computed once: nav graphs shared by every
Scene object of a version, the in-memory matrix that answers vector search exactly as the
index does, embeddings of repeated texts; deleting a scene forgets them."""
from __future__ import annotations

import numpy as np
import pytest

import herodb
from factories import small_house
from herodb.embed import register
from herodb.errors import FailedPrecondition
from herodb.scene import embed_cached


@pytest.fixture
def db(tmp_path):
    with herodb.open(tmp_path / "db") as d:
        d.write_scene("house", small_house(40))
        yield d


def test_nav_graph_is_shared_per_version(db):
    a, b = db.scene("house"), db.scene("house", version=1)
    assert a is not b and a.nav_graph() is b.nav_graph()
    db.write_scene("house", small_house(41))
    assert db.scene("house").nav_graph() is not a.nav_graph()     # version 2: its own


def test_deleting_forgets_what_was_derived(db):
    first = db.scene("house").nav_graph()
    db.delete_scene("house")
    db.write_scene("house", small_house(7))   # same scene id and version number again
    again = db.scene("house")
    assert again.version == 1 and again.nav_graph() is not first
    assert len(again.nav_graph().ids) == len(again.table("navnodes"))


@pytest.mark.parametrize("filters", [
    {}, {"layer": "object"}, {"layer": "room"}, {"floor_id": 1}, {"room_id": 10},
    {"node_ids": [100, 101, 102, 5]}, {"layer": "object", "room_id": 11, "k": 3},
    {"k": 1000},
])
def test_in_memory_search_answers_as_the_index_does(db, filters):
    scene = db.scene("house")
    space = scene.space()
    rng = np.random.default_rng(0)
    for _ in range(5):
        v = rng.normal(size=space["dim"])
        opts = {"k": 10, **filters}
        want = db.vectors.search(space["model_id"], v, scene_id=scene.scene_id,
                                 version=scene.version, **opts)
        got = scene.search(vector=v, **opts)
        assert got.column_names == want.column_names
        assert got.schema.types == want.schema.types
        assert got.column("node_id").to_pylist() == want.column("node_id").to_pylist()
        for c in ("layer", "floor_id", "room_id", "label"):
            assert got.column(c).to_pylist() == want.column(c).to_pylist()
        np.testing.assert_allclose(got.column("score").to_numpy(),
                                   want.column("score").to_numpy(), atol=1e-5)


class CountingEmbedder:
    model_id, dim, has_image_tower = "test-counting:3", 3, False

    def __init__(self) -> None:
        self.calls = 0

    def embed_text(self, texts):
        self.calls += 1
        return np.asarray([[len(t), 1.0, 0.5] for t in texts], np.float32)

    def embed_images(self, images):
        raise FailedPrecondition(f"{self.model_id} has no image tower")


def test_repeated_texts_are_embedded_once():
    e = register(CountingEmbedder())
    first = embed_cached(e, "find the bed")
    assert embed_cached(e, "find the bed") is first and e.calls == 1
    embed_cached(e, "find the sofa")
    assert e.calls == 2
    with pytest.raises(ValueError):
        first[0] = 3.0          # shared, so read-only
    other = register(CountingEmbedder())   # a re-registered model: its own embeddings
    embed_cached(other, "find the bed")
    assert other.calls == 1


def test_scenes_lists_counts_and_versions(db):
    db.write_scene("house", small_house(3))
    db.write_scene("flat", small_house(0))
    infos = {i.name: i for i in db.scenes()}
    assert [i for i in infos] == ["flat", "house"]
    assert infos["house"].versions == (1, 2) and infos["house"].current_version == 2
    for name, info in infos.items():
        assert info.counts == db.scene(name).counts()
