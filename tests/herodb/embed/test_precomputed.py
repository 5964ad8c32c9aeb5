from __future__ import annotations

import numpy as np
import pytest

from herodb.embed import load_embedder
from herodb.embed.precomputed import PrecomputedEmbedder
from herodb.errors import FailedPrecondition, InvalidArgument


def test_validate_normalises_and_refuses_bad_vectors() -> None:
    emb = PrecomputedEmbedder("my-robot-clip", 4)
    out = emb.validate([[3.0, 0, 4.0, 0], [0, 0, 0, 2.0]])
    np.testing.assert_allclose(out, [[0.6, 0, 0.8, 0], [0, 0, 0, 1.0]], atol=1e-7)
    assert out.dtype == np.float32
    with pytest.raises(InvalidArgument, match="N x 4"):
        emb.validate(np.ones((2, 5)))
    with pytest.raises(InvalidArgument, match="row 1, field 'vector'"):
        emb.validate([[1, 0, 0, 0], [np.nan, 0, 0, 0]])
    with pytest.raises(InvalidArgument, match="row 0.*all-zero|all-zero"):
        emb.validate([[0, 0, 0, 0]])
    with pytest.raises(FailedPrecondition, match="query vector"):
        emb.embed_text(["bed"])
    with pytest.raises(FailedPrecondition):
        emb.embed_images([np.zeros((4, 4, 3), np.uint8)])
    with pytest.raises(InvalidArgument, match="dim"):
        PrecomputedEmbedder("x", 0)


def test_registry_parses_precomputed_specs() -> None:
    emb = load_embedder("precomputed:lab:scanner-v2:512")
    assert (emb.model_id, emb.dim) == ("precomputed:lab:scanner-v2:512", 512)
    for bad in ("precomputed:x", "precomputed:x:0", "precomputed::12", "word2vec:x", 7):
        with pytest.raises(InvalidArgument):
            load_embedder(bad)
