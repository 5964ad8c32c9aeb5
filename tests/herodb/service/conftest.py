"""A real server on a loopback port over a database holding the small house twice: `house`
(client-supplied 4-D vectors, so text search needs mode="text" or a vector) and `words` (the
same vectors in the space of a tiny registered keyword embedder, so grounding and text
queries embed by hand-checkable rules)."""
from __future__ import annotations

import numpy as np
import pytest

import herodb
from factories import small_house
from herodb.embed import register
from herodb.model import EmbeddingSet
from herodb.service.server import ServerConfig, start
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


@pytest.fixture(scope="session")
def token_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("tokens") / "tokens.txt"
    p.write_text("# test tokens\n" + "".join(f"{t} {r}\n" for r, t in TOKENS.items()))
    return p


@pytest.fixture(scope="module")
def db_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("served") / "db"
    fill(path)
    return path


@pytest.fixture(scope="module")
def server(db_path, token_file):
    s = start(ServerConfig(db=db_path, port=0, token_file=token_file, workers=8))
    yield s
    s.stop(grace=2.0)


@pytest.fixture
def fresh_server(tmp_path, token_file):
    """A server over a database of its own, for tests that change it."""
    fill(tmp_path / "db")
    s = start(ServerConfig(db=tmp_path / "db", port=0, token_file=token_file, workers=4))
    yield s
    s.stop(grace=2.0)


def client_for(server, role: str | None = "read", **options) -> Client:
    return Client(f"127.0.0.1:{server.port}", token=TOKENS[role] if role else None,
                  timeout=options.pop("timeout", 20.0), **options)


@pytest.fixture
def client(server):
    with client_for(server) as c:
        yield c


@pytest.fixture
def admin(server):
    with client_for(server, "admin") as c:
        yield c
