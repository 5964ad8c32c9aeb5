"""Embedders: turn texts and images into unit vectors of a named embedding space."""
from herodb.embed.base import Embedder
from herodb.embed.registry import (DEFAULT_TEXT_EMBEDDER, is_loaded, load_embedder,
                                   register)

__all__ = ["DEFAULT_TEXT_EMBEDDER", "Embedder", "is_loaded", "load_embedder", "register"]
