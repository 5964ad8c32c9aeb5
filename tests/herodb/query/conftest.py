"""The HQL fixture: the toy house (hql_fixtures.toy_house) written twice, v1 plain and v2 with
30 extra objects, with the toy text embedder registered."""
from __future__ import annotations

import numpy as np
import pytest

import herodb
from herodb.embed import register
from hql_fixtures import TOY_SPACE, ToyAxes, toy_house


@pytest.fixture(scope="session")
def hql_db(tmp_path_factory):
    register(ToyAxes())
    db = herodb.open(tmp_path_factory.mktemp("hql") / "db")
    db.write_scene("house", toy_house())
    db.write_scene("house", toy_house(n_extra_objects=30))
    yield db
    db.close()


@pytest.fixture(scope="session")
def vectors(hql_db) -> dict[int, np.ndarray]:
    """node id -> stored unit vector of the current version."""
    s = hql_db.scene("house").embedding_set(TOY_SPACE)
    return {int(i): v for i, v in zip(s.node_ids, s.vectors)}
