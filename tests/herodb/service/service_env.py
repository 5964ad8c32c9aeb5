"""What the service tests share: a database holding the small house twice: `house`
(client-supplied 4-D vectors, so text search needs mode="text" or a vector) and `words` (the
same vectors in the space of a tiny registered keyword embedder, so grounding and text
queries embed by hand-checkable rules)."""
from __future__ import annotations

import numpy as np

import herodb
from factories import small_house
from herodb.embed import register
from herodb.model import EmbeddingSet
from herodb_client import Client

WORDS_SPACE = "test-words:4"
# axes: kitchen-ness, bedroom-ness, furniture-ness, box-ness (as in factories.small_house)
_AXES = {"kitchen": [1, 0, 0.1, 0], "bedroom": [0, 1, 0.1, 0], "refrigerator": [0.8, 0, 1, 0],
         "fridge": [0.8, 0, 1, 0], "table": [0.5, 0, 1, 0], "bed": [0, 0.8, 1, 0],
         "carton": [0.2, 0, 0.2, 1], "box": [0.2, 0, 0.2, 1]}
TOKENS = {"read": "r-0123456789abcdef", "write": "w-0123456789abcdef",
          "admin": "a-0123456789abcdef"}


class WordEmbedder:
    """Sum of the axis vectors of the known words in a text (unit length)."""

    model_id, dim, has_image_tower = WORDS_SPACE, 4, False

    def embed_text(self, texts: list[str]) -> np.ndarray:
        out = []
        for text in texts:
            v = sum((np.array(_AXES[w], float) for w in text.lower().split() if w in _AXES),
                    np.full(4, 1e-3))
            out.append(v / np.linalg.norm(v))
        return np.asarray(out, np.float32)

    def embed_images(self, images):
        raise NotImplementedError


def words_house():
    g = small_house()
    g.embeddings = [EmbeddingSet(WORDS_SPACE, e.node_ids, e.vectors) for e in g.embeddings]
    return g


def fill(path) -> None:
    register(WordEmbedder())
    with herodb.open(path) as db:
        db.write_scene("house", small_house())
        db.write_scene("words", words_house())


def client_for(server, role: str | None = "read", **options) -> Client:
    return Client(f"127.0.0.1:{server.port}", token=TOKENS[role] if role else None,
                  timeout=options.pop("timeout", 20.0), **options)
