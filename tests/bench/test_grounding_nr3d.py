"""Nr3D grounding study: the class mapping and utterances of the real data, the metric on
hand-built top-1 lists, and the evaluation loop on a scene whose answers are known."""
from __future__ import annotations

from types import SimpleNamespace

import pyarrow as pa
import pytest

from bench import grounding_nr3d as g


@pytest.fixture(scope="module")
def scannet(shared_data):
    return shared_data / "scannet-scene0000_00"


def test_utterances_and_class_mapping(scannet):
    utterances = g.load_utterances(scannet / "nr3d_utterances.json")
    assert len(utterances) == 155
    assert utterances[2] == ("nightstand", "night stand to the right of the bed")
    table = g.raw_to_nyu40(scannet / "scannetv2-labels.combined.tsv")
    assert [table[c] for c in ("stool", "trash can", "kitchen cabinets", "nightstand", "window")] \
        == ["otherprop", "otherfurniture", "cabinet", "night stand", "window"]


def test_class_accuracy_and_chance():
    assert g.class_accuracy(["cabinet", "chair", None, "table"],
                            ["cabinet", "table", "table", "table"]) == pytest.approx(50.0)
    assert g.class_accuracy([], []) != g.class_accuracy([], [])          # NaN
    # 4 objects: 2 cabinets, 1 table, 1 chair; wanted cabinet then window -> mean(2/4, 0)
    assert g.chance(["cabinet", "cabinet", "table", "chair"], ["cabinet", "window"]) == pytest.approx(25.0)


class KnownScene:
    """Answers: ground() names the first word of the text; search() always says 'cabinet'."""

    def ground(self, text):
        return SimpleNamespace(objects=[SimpleNamespace(label=text.split()[0].lower())])

    def search(self, text, layer, k):
        return pa.table({"label": ["cabinet"]})


def test_evaluate_scores_each_method_and_query():
    utterances = [("table", "Table by the window."), ("kitchen cabinets", "cabinet under the sink")]
    nyu = {"table": "table", "kitchen cabinets": "cabinet"}.__getitem__
    rows = g.evaluate(KnownScene(), utterances, nyu)
    got = {(r["index"], r["method"], r["query"]): (r["top1_label"], r["success"]) for r in rows}
    assert got == {
        (0, "ground", "full utterance"): ("table", 1),
        (0, "ground", "class noun"): ("table", 1),
        (0, "object search", "full utterance"): ("cabinet", 0),
        (0, "object search", "class noun"): ("cabinet", 0),
        (1, "ground", "full utterance"): ("cabinet", 1),
        (1, "ground", "class noun"): ("kitchen", 0),
        (1, "object search", "full utterance"): ("cabinet", 1),
        (1, "object search", "class noun"): ("cabinet", 1),
    }
    summary = g.summarise(rows, ["table", "cabinet", "cabinet", "chair"])
    ground_noun = next(s for s in summary if s["method"] == "ground" and s["query"] == "class noun")
    assert (ground_noun["all"], ground_noun["table"], ground_noun["kitchen cabinets"]) == (50.0, 100.0, 0.0)
    assert summary[-1]["all"] == pytest.approx(100 * (1 / 4 + 2 / 4) / 2)   # chance


@pytest.fixture(scope="module")
def small_study(scannet, tmp_path_factory):
    """The study on the real ingest of the ScanNet cloud, first five utterances."""
    import herodb

    db = herodb.open(tmp_path_factory.mktemp("nr3d") / "db")
    db.ingest(str(scannet), scene=g.SCENE, format="scannet-pointcloud")
    scene = db.scene(g.SCENE)
    table = g.raw_to_nyu40(scannet / "scannetv2-labels.combined.tsv")
    utterances = g.load_utterances(scannet / "nr3d_utterances.json")[:5]
    rows = g.evaluate(scene, utterances, lambda c: table.get(c, c))
    labels = scene.table("objects").column("label").to_pylist()
    yield scene, utterances, rows, labels
    db.close()


def test_small_study_on_the_real_scan(small_study):
    scene, utterances, rows, labels = small_study
    assert scene.stats["oracle_labels"] is True
    assert len(rows) == len(utterances) * len(g.METHODS) * len(g.QUERIES)
    for r in rows:
        assert r["top1_label"] in labels                 # an object of this scene
        assert r["success"] == int(r["top1_label"] == r["nyu40_class"])
    # the top-1 of plain object search is the best-scoring object of the scene for that text
    r = next(r for r in rows if r["method"] == "object search" and r["query"] == "class noun")
    hits = scene.search(r["text"], layer="object", k=len(labels))
    assert hits.column("label").to_pylist()[0] == r["top1_label"]
    summary = g.summarise(rows, labels)
    for s in summary[:-1]:
        mine = [x["success"] for x in rows if x["method"] == s["method"] and x["query"] == s["query"]]
        assert s["all"] == pytest.approx(100 * sum(mine) / len(mine))
