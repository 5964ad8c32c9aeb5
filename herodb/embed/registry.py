"""Embedders by model_id: the string a scene version records is the spec that loads its
embedder back. Specs:

- `text:all-MiniLM-L6-v2`
- `open_clip:<model>:<pretrained tag or checkpoint path>` (weights looked up as in
  `herodb.embed.clip`)
- `precomputed:<name>:<dim>` (client-supplied vectors; cannot embed queries)

Loaded embedders are cached per process. Random-weight open_clip models
(`open_clip:<model>:random-seed<N>`) are never built from a spec; tests construct one with
`OpenClipEmbedder(..., allow_random_init=True)` and `register` it.
"""
from __future__ import annotations

import re
import threading

from herodb.embed.base import Embedder
from herodb.errors import FailedPrecondition, InvalidArgument

DEFAULT_TEXT_EMBEDDER = "text:all-MiniLM-L6-v2"

_cache: dict[str, Embedder] = {}
_lock = threading.Lock()


def load_embedder(spec: str) -> Embedder:
    """The embedder whose model_id is `spec`, built once per process."""
    if not isinstance(spec, str):
        raise InvalidArgument(f"embedder spec must be a string, got {type(spec).__name__}",
                              field="model_id")
    with _lock:
        if spec not in _cache:
            embedder = _build(spec)
            # A relative checkpoint path resolves to an absolute one in model_id.
            _cache[spec] = _cache.setdefault(embedder.model_id, embedder)
        return _cache[spec]


def is_loaded(spec: str) -> bool:
    """Whether `load_embedder(spec)` would return a cached embedder without building one."""
    with _lock:
        return spec in _cache


def register(embedder: Embedder) -> Embedder:
    """Make `load_embedder(embedder.model_id)` return this instance (test models, or an
    embedder configured beyond what a spec says, e.g. another batch size)."""
    if not isinstance(embedder, Embedder):
        raise InvalidArgument("not an Embedder (needs model_id, dim, has_image_tower, "
                              "embed_text, embed_images)", field="embedder")
    with _lock:
        _cache[embedder.model_id] = embedder
    return embedder


def _build(spec: str) -> Embedder:
    kind, _, rest = spec.partition(":")
    if kind == "text":
        if spec != DEFAULT_TEXT_EMBEDDER:
            raise InvalidArgument(f"unknown text embedder {rest!r}; the one shipped is "
                                  f"{DEFAULT_TEXT_EMBEDDER!r}", field="model_id")
        from herodb.embed.text import MiniLMEmbedder
        return MiniLMEmbedder()
    if kind == "open_clip":
        model, sep, pretrained = rest.partition(":")
        if not model or not sep or not pretrained:
            raise InvalidArgument(f"expected open_clip:<model>:<pretrained tag or path>, got "
                                  f"{spec!r}", field="model_id")
        if re.fullmatch(r"random-seed\d+", pretrained):
            raise FailedPrecondition(
                f"{spec!r} is a randomly initialised test model; it is only available once "
                "a test registers it (herodb.embed.register)")
        from herodb.embed.clip import OpenClipEmbedder
        return OpenClipEmbedder(model, pretrained)
    if kind == "precomputed":
        name, sep, dim = rest.rpartition(":")
        if not name or not sep or not dim.isdigit() or int(dim) < 1:
            raise InvalidArgument(f"expected precomputed:<name>:<dim>, got {spec!r}",
                                  field="model_id")
        from herodb.embed.precomputed import PrecomputedEmbedder
        return PrecomputedEmbedder(spec, int(dim))
    raise InvalidArgument(f"unknown embedder {spec!r}; expected text:..., open_clip:... or "
                          "precomputed:<name>:<dim>", field="model_id")
