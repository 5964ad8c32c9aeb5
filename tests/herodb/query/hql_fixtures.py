"""Shared by the HQL tests and bench/hql.py: small_house with its toy 4-D vectors relabelled
into a toy *text* space, and the embedder of that space. The toy embedder maps words onto the
four axes small_house's vectors mean (kitchen-ness, bedroom-ness, furniture-ness, box-ness), so
similarity scores can be checked by hand."""
from __future__ import annotations

import numpy as np

from factories import small_house
from herodb.model import EmbeddingSet

TOY_SPACE = "toy:axes"
_AXES = {"kitchen": 0, "cook": 0, "bedroom": 1, "sleep": 1, "furniture": 2, "table": 2,
         "box": 3, "carton": 3}


class ToyAxes:
    """A real (if tiny) text embedder: bag of known words over the four axes."""
    model_id, dim, has_image_tower = TOY_SPACE, 4, False

    def embed_text(self, texts: list[str]) -> np.ndarray:
        out = np.zeros((len(texts), 4), np.float32)
        for i, text in enumerate(texts):
            for word in text.lower().split():
                if word in _AXES:
                    out[i, _AXES[word]] += 1
            if not out[i].any():
                out[i, :] = 0.5                  # no known word: the centre of the space
        return out / np.linalg.norm(out, axis=1, keepdims=True)

    def embed_images(self, images):
        raise NotImplementedError


def toy_house(n_extra_objects: int = 0):
    g = small_house(n_extra_objects=n_extra_objects)
    (emb,) = g.embeddings
    g.embeddings = [EmbeddingSet(TOY_SPACE, emb.node_ids, emb.vectors)]
    return g
