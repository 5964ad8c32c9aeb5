"""Updates of a scene whose vectors live in a space HeroDB embeds text into (a real text
model): only relabelled and added objects get new vectors, and every version keeps exactly
one vector row per node. An update's embedding sets hold only the part's nodes, so an object
that merely changed (a failed push) once looked vector-less there, was embedded again, and
its old open row stayed open beside the new one."""
from __future__ import annotations

import collections

import numpy as np

import herodb
from factories import small_house
from herodb.embed import load_embedder
from herodb.model import EmbeddingSet

TEXT = "text:all-MiniLM-L6-v2"


def _house():
    g = small_house(n_extra_objects=10, seed=5)
    ids = [o.id for o in g.objects] + [r.id for r in g.rooms]
    v = np.random.default_rng(0).normal(size=(len(ids), 384)).astype(np.float32)
    g.embeddings = [EmbeddingSet(TEXT, np.array(ids, np.int64),
                                 v / np.linalg.norm(v, axis=1, keepdims=True))]
    return g


def _vectors(scene) -> dict[int, bytes]:
    es = scene.embedding_set(TEXT)
    counts = collections.Counter(es.node_ids.tolist())
    assert max(counts.values()) == 1, {n: c for n, c in counts.items() if c > 1}
    return {int(n): v.tobytes() for n, v in zip(es.node_ids, es.vectors)}


def test_push_reports_keep_one_unchanged_vector_per_node(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", _house())
        before = _vectors(db.scene("house"))
        # carton 23 has interactive node 50: a failed push drops the node (the part's vector
        # rows change for it), a successful one brings it back
        for succeeded in (False, True, False):
            db.scene("house").report_interaction(23, succeeded)
            assert _vectors(db.scene("house")) == before
        for v in range(1, db.scene("house").version + 1):
            assert _vectors(db.scene("house", version=v)) == before


def test_relabelled_and_added_objects_get_one_new_vector(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", _house())
        before = _vectors(db.scene("house"))
        db.update("house", [{"op": "set_label", "object_id": 22, "label": "sofa",
                             "caption": "green"},
                            {"op": "add_object", "label": "stool", "bbox_min": [4.3, 1.45, 0.0],
                             "bbox_max": [4.5, 1.65, 0.5], "movable": True}])
        scene = db.scene("house")
        after = _vectors(scene)
        stool = max(o["object_id"] for o in scene.table("objects").to_pylist()
                    if o["label"] == "stool")
        want = np.asarray(load_embedder(TEXT).embed_text(["sofa green", "stool"]), np.float32)
        assert np.allclose(np.frombuffer(after[22], np.float32), want[0], atol=1e-5)
        assert np.allclose(np.frombuffer(after[stool], np.float32), want[1], atol=1e-5)
        assert {n: v for n, v in after.items() if n not in (22, stool)} == {
            n: v for n, v in before.items() if n != 22}
        db.scene("house").report_interaction(stool, False)
        assert _vectors(db.scene("house")) == after
