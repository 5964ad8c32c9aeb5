"""The `Embedder` protocol and the input/output checks every backend shares."""
from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from herodb.errors import InvalidArgument


@runtime_checkable
class Embedder(Protocol):
    """Turns texts and/or images into unit vectors of one embedding space.

    `model_id` names the space (it is recorded with every scene version and is the spec
    `herodb.embed.load_embedder` takes back); `dim` is the vector length.
    """

    model_id: str
    dim: int
    has_image_tower: bool

    def embed_text(self, texts: list[str]) -> np.ndarray:
        """N x dim float32, unit rows."""
        ...

    def embed_images(self, images: list[np.ndarray]) -> np.ndarray:
        """N x dim float32, unit rows, from H x W x 3 uint8 RGB arrays. Raises
        `FailedPrecondition` for an embedder without an image tower."""
        ...


def check_texts(texts: Sequence[str]) -> list[str]:
    if isinstance(texts, str):
        raise InvalidArgument("expected a list of strings, got one string", field="texts")
    out = list(texts)
    for i, text in enumerate(out):
        if not isinstance(text, str):
            raise InvalidArgument(f"expected a string, got {type(text).__name__}",
                                  row=i, field="texts")
    return out


def check_images(images: Sequence[np.ndarray]) -> list[np.ndarray]:
    out = list(images)
    for i, image in enumerate(out):
        if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3 \
                or image.shape[2] != 3 or 0 in image.shape:
            what = (f"{image.dtype} array of shape {image.shape}" if isinstance(image, np.ndarray)
                    else type(image).__name__)
            raise InvalidArgument(f"expected an H x W x 3 uint8 RGB array, got {what}",
                                  row=i, field="images")
    return out


def unit_rows(vectors: object, dim: int, *, field: str = "vector") -> np.ndarray:
    """`vectors` as an N x dim float32 array with unit rows; rows that are not finite or are
    all zeros are refused, naming the row."""
    v = np.asarray(vectors, dtype=np.float32)
    if v.ndim == 1 and v.size == dim:
        v = v[None, :]
    if v.ndim != 2 or v.shape[1] != dim:
        raise InvalidArgument(f"expected N x {dim} values, got shape {v.shape}", field=field)
    finite = np.isfinite(v).all(axis=1)
    if not finite.all():
        raise InvalidArgument("NaN or infinite value", row=int(np.argmin(finite)), field=field)
    norms = np.linalg.norm(v, axis=1)
    if (norms == 0).any():
        raise InvalidArgument("all-zero vector has no direction", row=int(np.argmin(norms)),
                              field=field)
    return (v / norms[:, None]).astype(np.float32)
