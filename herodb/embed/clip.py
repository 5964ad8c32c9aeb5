"""open_clip image/text embedder: any open_clip model with a pretrained tag or a checkpoint.

Weights are loaded from a local checkpoint path, or for a tag from the Hugging Face cache
(`$HF_HOME/hub`) or open_clip's cache directory (`cache_dir`, default
`$HERODB_OPEN_CLIP_CACHE`). Missing weights raise `FailedPrecondition` saying how to supply
them; a randomly initialised model exists only through `allow_random_init=True` (tests), and
its model_id says so (`open_clip:<model>:random-seed<N>`).
"""
from __future__ import annotations

import logging
import os
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import open_clip
import torch
from PIL import Image

from herodb.embed.base import check_images, check_texts, unit_rows
from herodb.errors import FailedPrecondition, InvalidArgument

CACHE_ENV = "HERODB_OPEN_CLIP_CACHE"
_CHECKPOINT_SUFFIXES = (".pt", ".pth", ".bin", ".safetensors", ".ckpt")


@contextmanager
def _quiet_open_clip():
    """Silence open_clip's "initialized randomly" warning where random weights are asked for."""
    logger = logging.getLogger("open_clip")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


def _is_path(pretrained: str) -> bool:
    return os.sep in pretrained or pretrained.endswith(_CHECKPOINT_SUFFIXES)


class OpenClipEmbedder:
    """CPU, fp32, eval-mode open_clip model; texts and images are embedded in batches of
    `batch_size` under `torch.no_grad`, so results do not depend on batching."""

    has_image_tower = True

    def __init__(self, model_name: str, pretrained: str | Path | None = None, *,
                 batch_size: int = 32, cache_dir: str | Path | None = None,
                 allow_random_init: bool = False, seed: int = 0) -> None:
        if model_name not in open_clip.list_models():
            raise InvalidArgument(f"unknown open_clip model {model_name!r} "
                                  "(see open_clip.list_models())", field="model")
        if batch_size < 1:
            raise InvalidArgument(f"batch_size must be positive, got {batch_size}",
                                  field="batch_size")
        self.batch_size = batch_size
        if allow_random_init:
            if pretrained is not None:
                raise InvalidArgument("allow_random_init and pretrained weights exclude each "
                                      "other", field="pretrained")
            with torch.random.fork_rng(), _quiet_open_clip():
                torch.manual_seed(seed)
                model, preprocess = self._create(model_name, None, None)
            self.model_id = f"open_clip:{model_name}:random-seed{seed}"
        else:
            if pretrained is None:
                raise FailedPrecondition(
                    f"open_clip model {model_name!r} needs weights: a pretrained tag "
                    f"({', '.join(open_clip.list_pretrained_tags_by_model(model_name)) or 'none'}"
                    ") or a local checkpoint path")
            pretrained = str(pretrained)
            if _is_path(pretrained):
                pretrained = str(Path(pretrained).expanduser().resolve())
                if not Path(pretrained).is_file():
                    raise FailedPrecondition(f"open_clip checkpoint {pretrained} does not exist")
            elif pretrained not in open_clip.list_pretrained_tags_by_model(model_name):
                raise InvalidArgument(
                    f"open_clip model {model_name!r} has no pretrained tag {pretrained!r}; tags: "
                    f"{', '.join(open_clip.list_pretrained_tags_by_model(model_name)) or 'none'}",
                    field="pretrained")
            cache = cache_dir if cache_dir is not None else os.environ.get(CACHE_ENV)
            model, preprocess = self._create(model_name, pretrained, cache)
            self.model_id = f"open_clip:{model_name}:{pretrained}"
        self.model = model.eval()
        self.preprocess = preprocess
        self.tokenizer = open_clip.get_tokenizer(model_name)
        self.dim = int(open_clip.get_model_config(model_name)["embed_dim"])

    @staticmethod
    def _create(model_name: str, pretrained: str | None, cache_dir: str | Path | None):
        try:
            model, _, preprocess = open_clip.create_model_and_transforms(
                model_name, pretrained=pretrained, device="cpu", precision="fp32",
                cache_dir=None if cache_dir is None else str(cache_dir))
        except RuntimeError as e:
            if pretrained is None or _is_path(pretrained):
                raise
            raise FailedPrecondition(
                f"weights for open_clip {model_name!r} tag {pretrained!r} are not available "
                f"offline ({e}). Supply them by either: placing them in the Hugging Face cache "
                f"(HF_HOME, now {os.environ.get('HF_HOME', '~/.cache/huggingface')}) or in an "
                f"open_clip cache directory named by ${CACHE_ENV}; or passing a local "
                f"checkpoint file as the pretrained part: "
                f"open_clip:{model_name}:/path/to/open_clip_model.safetensors") from None
        return model, preprocess

    def embed_text(self, texts: list[str]) -> np.ndarray:
        texts = check_texts(texts)
        return self._batched(texts, lambda batch: self.model.encode_text(self.tokenizer(batch)))

    def embed_images(self, images: list[np.ndarray]) -> np.ndarray:
        images = check_images(images)
        return self._batched(images, lambda batch: self.model.encode_image(
            torch.stack([self.preprocess(Image.fromarray(im)) for im in batch])))

    def _batched(self, items: list, encode) -> np.ndarray:
        out = np.empty((len(items), self.dim), np.float32)
        with torch.no_grad():
            for start in range(0, len(items), self.batch_size):
                batch = items[start:start + self.batch_size]
                out[start:start + len(batch)] = encode(batch).float().numpy()
        return unit_rows(out, self.dim, field="embedding") if items else out
