"""Vectors supplied by the client (its own perception stack): the space is named and sized,
vectors are validated and normalised, but nothing can be embedded here."""
from __future__ import annotations

import numpy as np

from herodb.embed.base import unit_rows
from herodb.errors import FailedPrecondition, InvalidArgument


class PrecomputedEmbedder:
    has_image_tower = False

    def __init__(self, model_id: str, dim: int) -> None:
        if not isinstance(model_id, str) or not model_id.strip():
            raise InvalidArgument("model_id must be a non-empty string", field="model_id")
        if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
            raise InvalidArgument(f"dim must be a positive integer, got {dim!r}", field="dim")
        self.model_id = model_id
        self.dim = int(dim)

    def validate(self, vectors: object, *, field: str = "vector") -> np.ndarray:
        """N x dim float32 unit rows; wrong shape, NaN/inf or all-zero rows are refused."""
        return unit_rows(vectors, self.dim, field=field)

    def embed_text(self, texts: list[str]) -> np.ndarray:
        raise FailedPrecondition(f"embedding space {self.model_id!r} holds client-supplied "
                                 "vectors; search it with a query vector, not text")

    def embed_images(self, images: list[np.ndarray]) -> np.ndarray:
        raise FailedPrecondition(f"embedding space {self.model_id!r} holds client-supplied "
                                 "vectors; it cannot embed images")
