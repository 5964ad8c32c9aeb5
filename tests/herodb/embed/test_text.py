from __future__ import annotations

import numpy as np
import pytest

from herodb.embed import DEFAULT_TEXT_EMBEDDER, load_embedder
from herodb.errors import FailedPrecondition, InvalidArgument


@pytest.fixture(scope="module")
def minilm():
    return load_embedder(DEFAULT_TEXT_EMBEDDER)


def test_minilm_is_offline_unit_384(minilm) -> None:
    assert minilm.model_id == "text:all-MiniLM-L6-v2" and minilm.dim == 384
    assert not minilm.has_image_tower
    v = minilm.embed_text(["bed", "a kitchen"])
    assert v.shape == (2, 384) and v.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-5)
    assert load_embedder(DEFAULT_TEXT_EMBEDDER) is minilm  # cached per process


def test_minilm_semantics(minilm) -> None:
    bed, bedroom, fridge, sofa, couch = minilm.embed_text(
        ["bed", "bedroom", "refrigerator", "sofa", "couch"])
    assert bed @ bedroom > bed @ fridge + 0.1
    assert sofa @ couch > sofa @ fridge + 0.1


def test_minilm_batching_and_errors(minilm) -> None:
    texts = [f"object number {i} on the table" for i in range(70)]
    np.testing.assert_allclose(minilm.embed_text(texts)[5], minilm.embed_text(texts[5:6])[0],
                               atol=1e-5)
    with pytest.raises(FailedPrecondition, match="text only"):
        minilm.embed_images([np.zeros((8, 8, 3), np.uint8)])
    with pytest.raises(InvalidArgument, match="one string"):
        minilm.embed_text("bed")
    with pytest.raises(InvalidArgument, match="text embedder"):
        load_embedder("text:bert-huge")
