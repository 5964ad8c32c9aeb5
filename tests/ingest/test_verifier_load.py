"""The text verifier loads its model only when there is a label to judge."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from ingest.navigation import ObstacleCandidate, TextVerifier

ROOT = Path(__file__).resolve().parents[2]


class CountingEmbedder:
    model_id, dim, has_image_tower = "counting", 4, False

    def __init__(self) -> None:
        self.texts: list[str] = []

    def embed_text(self, texts):
        self.texts += texts
        v = np.array([[len(t), t.count("a"), t.count("e"), 1.0] for t in texts], np.float32)
        return v / np.linalg.norm(v, axis=1, keepdims=True)


def _candidate(label: str) -> ObstacleCandidate:
    return ObstacleCandidate(object_id=0, position=np.zeros(3), half_extents=np.ones(2) * 0.2,
                             label=label)


def test_unlabelled_and_structural_candidates_embed_nothing():
    e = CountingEmbedder()
    v = TextVerifier(e)
    assert [v.score(_candidate(x)) for x in ("", "wall", "Floor")] == [0.0, 0.0, 0.0]
    assert e.texts == [] and v.calls == 3
    v.score(_candidate("carton"))             # the first text: the prompts, then the text
    assert e.texts[-1] == "a carton" and len(e.texts) == len(v.MOVABLE + v.FIXED) + 1
    v.score(_candidate("carton"))             # repeated texts are scored once
    assert len(e.texts) == len(v.MOVABLE + v.FIXED) + 1


def test_an_ingest_without_labels_never_loads_the_text_model(shared_data):
    """7-Scenes has no source labels: its objects have none, so MiniLM is never imported."""
    code = (
        "import json, sys\n"
        "from ingest.api import build\n"
        "from ingest.sources import open_source\n"
        "from herodb.embed.registry import DEFAULT_TEXT_EMBEDDER, is_loaded\n"
        f"src = open_source({str(shared_data / '7scenes-redkitchen')!r}, stride=25)\n"
        "r = build(src, config={'embed': {'embedder': 'none'}})\n"
        "print(json.dumps({'loaded': is_loaded(DEFAULT_TEXT_EMBEDDER),\n"
        "                  'imported': 'transformers' in sys.modules,\n"
        "                  'verifier': r.graph.stats['verifier'],\n"
        "                  'objects': r.graph.stats['counts']['objects']}))\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "clients" / "python")])}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         cwd=ROOT, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["objects"] > 0 and res["verifier"] == "text"
    assert not res["loaded"] and not res["imported"]
