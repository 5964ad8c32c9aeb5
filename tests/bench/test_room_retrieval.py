"""Room retrieval study: success of known rankings, queries of a generated house, view captions
of hand-built label images and the VPS aggregation on hand-built views with a fake embedder."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from bench import room_retrieval as rr
from bench.matching import region_iou
from ingest.sources.synthetic.categories import CATEGORY_ID
from ingest.visibility import RoomViews


def test_top1_success_of_known_rankings():
    match = {3: 10, 1: 11, 2: None}
    assert rr.top1_success([3, 1, 2], match, {10})
    assert not rr.top1_success([3, 1, 2], match, {11})
    assert rr.top1_success([1, 3], match, {10, 11})         # simple query: any of the type
    assert not rr.top1_success([2, 3], match, {10})         # unmatched built room
    assert not rr.top1_success([], match, {10})


def test_rank_by_cosine():
    vecs = {0: np.array([1.0, 0.0]), 1: np.array([0.0, 2.0]), 2: np.array([1.0, 1.0])}
    assert rr.rank(vecs, np.array([1.0, 0.1])) == [0, 2, 1]
    assert rr.rank(vecs, np.array([0.0, 1.0])) == [1, 2, 0]


def test_region_iou_of_a_square_and_a_rectangle():
    square = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)
    assert region_iou(square, (1.0, 0.0, 3.0, 2.0)) == pytest.approx(1 / 3, abs=0.03)
    assert region_iou(square, (0.0, 0.0, 2.0, 2.0)) == pytest.approx(1.0, abs=0.05)
    assert region_iou(square, (5.0, 5.0, 6.0, 6.0)) == 0.0


def test_queries_of_a_generated_house():
    (house,) = rr.pick_houses(1, 0)
    queries = rr.make_queries(house)
    types = {r.type for r in house.rooms}
    simple = [q for q in queries if q.kind == "simple"]
    assert sorted(q.text for q in simple) == sorted(types)
    for q in simple:
        assert q.accepted == {r.id for r in house.rooms if r.type == q.text}
    complex_ = [q for q in queries if q.kind == "complex"]
    assert complex_
    for q in complex_:
        (rid,) = q.accepted
        kind, label = q.text.removeprefix("the ").split(" with a ")
        assert house.room(rid).type == kind
        assert label in rr.furniture_labels(house, rid)
        siblings = [r.id for r in house.rooms if r.type == kind and r.id != rid]
        assert siblings and all(label not in rr.furniture_labels(house, s) for s in siblings)


def test_view_caption_lists_furniture_by_pixels():
    img = np.full((10, 20), CATEGORY_ID["wall"], np.int32)
    img[:5, :] = CATEGORY_ID["bed"]              # 100 px
    img[5:7, :10] = CATEGORY_ID["desk"]          # 20 px
    img[9, 0] = CATEGORY_ID["chair"]             # 1 px < 1%: not shown
    assert rr.view_caption(img) == "a view of a bed and a desk"
    assert rr.view_caption(np.full((4, 4), CATEGORY_ID["wall"])) == "a view of an empty room"


class OneHot:
    """Fake text embedder: one axis per distinct caption, in order of first appearance."""

    def __init__(self) -> None:
        self.axes: dict[str, int] = {}

    def embed_text(self, texts):
        for t in texts:
            self.axes.setdefault(t, len(self.axes))
        out = np.zeros((len(texts), 8), np.float32)
        for i, t in enumerate(texts):
            out[i, self.axes[t]] = 1.0
        return out


def test_view_vectors_weight_views_by_visibility():
    def view(label):
        return SimpleNamespace(labels=np.full((4, 4), CATEGORY_ID[label], np.int32))

    # room 0: two views of the bed seeing much of the room, one doorway view of the stove
    views = [view("bed"), view("bed"), view("stove")]
    result = SimpleNamespace(cloud=SimpleNamespace(views=views),
                             room_views=RoomViews(np.array([0, 0, 0]), np.array([0.5, 0.5, 0.1])),
                             graph=SimpleNamespace(rooms=[object()]))
    emb = OneHot()
    on = rr.view_vectors(result, emb, purify=True)[0]
    off = rr.view_vectors(result, emb, purify=False)[0]
    bed, stove = emb.axes["a view of a bed"], emb.axes["a view of a stove"]
    # two clusters (two distinct captions), one representative each; weights 0.5 and 0.1
    assert on[bed] == pytest.approx(0.5 / np.hypot(0.5, 0.1))
    assert on[stove] == pytest.approx(0.1 / np.hypot(0.5, 0.1))
    assert off[bed] == pytest.approx(off[stove]) == pytest.approx(1 / np.sqrt(2))


def test_summary_counts_successes():
    rows = [dict(method=m, kind=k, success=s) for m in rr.METHODS
            for k, s in (("simple", 1), ("simple", 0), ("complex", 1))]
    s = rr.summarise(rows)[0]
    assert (s["simple"], s["complex"], s["all"]) == ("1/2", "1/1", "2/3")
    assert s["all_rate"] == pytest.approx(200 / 3)


@pytest.fixture(scope="module")
def small_study(tmp_path_factory):
    """One house, rendered small, built with purify on and off and committed."""
    import herodb
    from herodb.embed import load_embedder

    (house,) = rr.pick_houses(1, 0)
    db = herodb.open(tmp_path_factory.mktemp("rooms") / "db")
    rows, info = rr.study_house(house, load_embedder(rr.EMBEDDER),
                                dict(width=160, height=120, stride=12), 30, db)
    yield house, db, rows, info
    db.close()


def test_small_study_on_one_house(small_study):
    house, db, rows, info = small_study
    queries = rr.make_queries(house)
    assert len(rows) == len(queries) * len(rr.METHODS)
    # text-only room vectors do not depend on purification (it acts on image embeddings)
    assert info["pipeline_max_diff"] == 0.0
    assert {s.name for s in db.scenes()} == {f"house{house.seed}-vps", f"house{house.seed}-plain"}
    for r in rows:
        q = next(q for q in queries if q.text == r["query"])
        assert r["success"] == int(r["top1_gt"] is not None and r["top1_gt"] in q.accepted)
    on = {r["query"]: r["success"] for r in rows if r["method"] == "pipeline, VPS on"}
    off = {r["query"]: r["success"] for r in rows if r["method"] == "pipeline, VPS off"}
    assert on == off
