"""Fixtures of the service tests: a real server on a loopback port (see service_env)."""
from __future__ import annotations

import pytest

from herodb.service.server import ServerConfig, start
from service_env import TOKENS, client_for, fill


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


@pytest.fixture
def client(server):
    with client_for(server) as c:
        yield c
