"""The server loads the embedders of the stored spaces before health says SERVING, so the
first Search does not stall every RPC while a model loads; one that cannot load leaves the
server serving, and Search in its space fails as it did without the warm-up."""
from __future__ import annotations

import logging
import socket
import threading

import grpc
import numpy as np
import pytest

import herodb
from factories import small_house
from herodb.embed import DEFAULT_TEXT_EMBEDDER, is_loaded, load_embedder, registry
from herodb.errors import FailedPrecondition
from herodb.model import EmbeddingSet
from herodb.service.server import ServerConfig, start
from herodb_client import Client, HeroDBClientError


@pytest.fixture
def empty_cache(monkeypatch):
    """An embedder cache of this test's own, so nothing an earlier test loaded counts."""
    monkeypatch.setattr(registry, "_cache", {})


def _db_in_space(path, model_id: str, dim: int) -> None:
    """The small house with its node vectors moved into `model_id` (fixed unit vectors)."""
    g = small_house()
    rng = np.random.default_rng(0)
    sets = []
    for e in g.embeddings:
        v = rng.normal(size=(len(e.node_ids), dim)).astype(np.float32)
        sets.append(EmbeddingSet(model_id, e.node_ids, v / np.linalg.norm(v, axis=1)[:, None]))
    g.embeddings = sets
    with herodb.open(path) as db:
        db.write_scene("house", g)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_text_model_loaded_once_serving(tmp_path, empty_cache):
    _db_in_space(tmp_path / "db", DEFAULT_TEXT_EMBEDDER, 384)
    assert not is_loaded(DEFAULT_TEXT_EMBEDDER)
    server = start(ServerConfig(db=tmp_path / "db", port=0))
    try:
        with Client(f"127.0.0.1:{server.port}", timeout=30.0) as c:
            assert c.health() == "SERVING"
            assert is_loaded(DEFAULT_TEXT_EMBEDDER)
            assert len(c.search("house", "kitchen", k=2)) == 2
    finally:
        server.stop(grace=2.0)


def test_not_serving_while_loading_and_calls_still_work(tmp_path, empty_cache, monkeypatch):
    space = "precomputed:toy:4"
    _db_in_space(tmp_path / "db", space, 4)
    building, release = threading.Event(), threading.Event()
    build = registry._build

    def blocked_build(spec):
        building.set()
        assert release.wait(30)
        return build(spec)

    monkeypatch.setattr(registry, "_build", blocked_build)
    port, started = _free_port(), []
    t = threading.Thread(target=lambda: started.append(
        start(ServerConfig(db=tmp_path / "db", port=port))))
    t.start()
    try:
        assert building.wait(30)
        with Client(f"127.0.0.1:{port}", timeout=30.0) as c:
            assert c.health() == "NOT_SERVING"
            assert c.health("herodb.v1.HeroDB") == "NOT_SERVING"
            assert [s.name for s in c.list_scenes()] == ["house"]
            release.set()
            t.join(30)
            assert started and c.health() == "SERVING"
            assert is_loaded(space)
    finally:
        release.set()
        t.join(30)
        for server in started:
            server.stop(grace=2.0)


def test_unavailable_embedder_still_serves(tmp_path, empty_cache, caplog):
    space = f"open_clip:ViT-B-32:{tmp_path / 'absent.pt'}"
    _db_in_space(tmp_path / "db", space, 4)
    with pytest.raises(FailedPrecondition) as direct:
        load_embedder(space)
    with caplog.at_level(logging.WARNING, logger="herodb.service.server"):
        server = start(ServerConfig(db=tmp_path / "db", port=0))
    try:
        warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
        assert len(warnings) == 1 and space in warnings[0] and str(direct.value) in warnings[0]
        with Client(f"127.0.0.1:{server.port}", timeout=30.0) as c:
            assert c.health() == "SERVING"
            assert [s.name for s in c.list_scenes()] == ["house"]
            with pytest.raises(HeroDBClientError) as e:
                c.search("house", "kitchen", space=space)
            assert e.value.code == grpc.StatusCode.FAILED_PRECONDITION
            assert str(direct.value) in e.value.details
    finally:
        server.stop(grace=2.0)
