"""CLIP path plumbing with a randomly initialised small open_clip model (no weights exist on
our machines): shapes, unit norm, batching, determinism, checkpoint loading, error text."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from herodb.embed import load_embedder, register
from herodb.embed.clip import OpenClipEmbedder
from herodb.errors import FailedPrecondition, InvalidArgument

MODEL = "ViT-S-32-alt"  # the smallest open_clip CLIP config (43M parameters, 256-d)
TEXTS = ["a wooden chair", "a double bed", "a fridge in the kitchen", "", "stairs going up"]


def images(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    sizes = [(120, 160), (224, 224), (50, 150), (240, 320)]
    return [rng.integers(0, 256, size=(*sizes[i % 4], 3), dtype=np.uint8) for i in range(n)]


@pytest.fixture(scope="module")
def clip() -> OpenClipEmbedder:
    return OpenClipEmbedder(MODEL, allow_random_init=True, seed=0, batch_size=4)


def test_shapes_and_unit_norm(clip: OpenClipEmbedder) -> None:
    assert clip.model_id == f"open_clip:{MODEL}:random-seed0"
    assert clip.dim == 256 and clip.has_image_tower
    text = clip.embed_text(TEXTS)
    image = clip.embed_images(images(3))
    assert text.shape == (5, 256) and image.shape == (3, 256)
    assert text.dtype == np.float32 and image.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(text, axis=1), 1.0, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(image, axis=1), 1.0, atol=1e-5)
    assert clip.embed_text([]).shape == (0, 256)
    # Different inputs give different vectors (the towers are wired, not constant).
    assert np.abs(text[0] - text[1]).max() > 1e-3 and np.abs(image[0] - image[1]).max() > 1e-3


def test_batching_does_not_change_results(clip: OpenClipEmbedder) -> None:
    pics = images(5, seed=1)
    batched = clip.embed_text(TEXTS), clip.embed_images(pics)  # batches of 4 and 1
    clip.batch_size = 1
    try:
        np.testing.assert_allclose(clip.embed_text(TEXTS), batched[0], atol=1e-5)
        np.testing.assert_allclose(clip.embed_images(pics), batched[1], atol=1e-5)
    finally:
        clip.batch_size = 4


def test_deterministic_per_seed(clip: OpenClipEmbedder) -> None:
    torch.manual_seed(1234)  # the global RNG state must not matter
    again = OpenClipEmbedder(MODEL, allow_random_init=True, seed=0, batch_size=4)
    other = OpenClipEmbedder(MODEL, allow_random_init=True, seed=1)
    np.testing.assert_array_equal(again.embed_text(TEXTS), clip.embed_text(TEXTS))
    assert other.model_id.endswith("random-seed1")
    assert np.abs(other.embed_text(TEXTS) - clip.embed_text(TEXTS)).max() > 1e-3


def test_local_checkpoint_path_loads_those_weights(clip: OpenClipEmbedder, tmp_path: Path
                                                   ) -> None:
    path = tmp_path / "ViT-S-32-alt-test.pt"
    torch.save(clip.model.state_dict(), path)
    loaded = OpenClipEmbedder(MODEL, path)
    assert loaded.model_id == f"open_clip:{MODEL}:{path}"
    np.testing.assert_allclose(loaded.embed_text(TEXTS), clip.embed_text(TEXTS), atol=1e-6)
    assert load_embedder(loaded.model_id).dim == 256


def test_missing_weights_say_how_to_supply_them(tmp_path: Path) -> None:
    with pytest.raises(FailedPrecondition) as err:
        OpenClipEmbedder("ViT-B-32", "openai", cache_dir=tmp_path)
    text = str(err.value)
    assert "HF_HOME" in text and "HERODB_OPEN_CLIP_CACHE" in text and "checkpoint" in text
    with pytest.raises(FailedPrecondition, match="does not exist"):
        OpenClipEmbedder(MODEL, tmp_path / "nope.pt")
    with pytest.raises(FailedPrecondition, match="needs weights"):
        OpenClipEmbedder(MODEL)  # no silent random weights
    with pytest.raises(FailedPrecondition, match="random"):
        load_embedder(f"open_clip:{MODEL}:random-seed7")
    with pytest.raises(InvalidArgument, match="no pretrained tag"):
        OpenClipEmbedder("ViT-B-32", "not-a-tag")
    with pytest.raises(InvalidArgument, match="unknown open_clip model"):
        OpenClipEmbedder("ViT-Z-99", allow_random_init=True)


def test_bad_images_are_refused_naming_the_row(clip: OpenClipEmbedder) -> None:
    good = images(1)[0]
    with pytest.raises(InvalidArgument, match="row 1, field 'images'"):
        clip.embed_images([good, good.astype(np.float32)])
    with pytest.raises(InvalidArgument, match="row 0"):
        clip.embed_images([good[:, :, 0]])


def test_registered_test_model_loads_by_model_id(clip: OpenClipEmbedder) -> None:
    register(clip)
    assert load_embedder(clip.model_id) is clip
