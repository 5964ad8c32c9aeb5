"""Many scenes: one-query catalog, metadata filters, search over every scene's current version."""
from __future__ import annotations

import numpy as np
import pytest

import herodb
from factories import small_house
from herodb.catalog import catalog, find_scenes, search_scenes
from herodb.errors import InvalidArgument


@pytest.fixture()
def fleet(tmp_path):
    db = herodb.open(tmp_path / "db")
    for i in range(5):
        g = small_house(seed=i)
        g.stats = {"counts": {"objects": len(g.objects)}, "city": "oslo" if i % 2 else "rome"}
        if i == 3:                       # only this house has a piano (box-ness axis)
            g.objects[3].label = "piano"
        db.write_scene(f"house-{i}", g)
    old = small_house(seed=9)
    db.write_scene("house-0", old)       # house-0 v2: its v1 vectors must not be returned
    yield db
    db.close()


def test_catalog_has_every_scene_at_its_current_version(fleet):
    rows = catalog(fleet).to_pylist()
    assert [r["name"] for r in rows] == [f"house-{i}" for i in range(5)]
    assert {r["name"]: r["version"] for r in rows}["house-0"] == 2


def test_find_scenes_by_metadata(fleet):
    assert find_scenes(fleet, stats={"city": "oslo"}) == ["house-1", "house-3"]
    assert find_scenes(fleet, source="small_house", min_objects=4) == \
        [f"house-{i}" for i in range(1, 5)]    # house-0 v2 has no stats counts


def test_search_over_all_scenes_names_each_hit_and_uses_current_versions(fleet):
    box = [0.0, 0.0, 0.0, 1.0]
    hits = search_scenes(fleet, vector=box, k=5, layer="object")
    assert hits.num_rows == 5
    assert set(hits["scene"].to_pylist()) == {f"house-{i}" for i in range(5)}
    assert set(hits["node_id"].to_pylist()) == {23}          # the carton of every house
    assert np.all(np.diff(hits["score"].to_numpy()) <= 1e-6)
    # house-0 shows up once (v2), not twice (v1 rows are still in the table)
    assert hits["scene"].to_pylist().count("house-0") == 1
    only = search_scenes(fleet, vector=box, k=3, scenes=["house-3"])
    assert set(only["scene"].to_pylist()) == {"house-3"}
    # a few named scenes are searched one by one in memory: what the index finds for them
    names = ["house-0", "house-3"]
    each = search_scenes(fleet, vector=box, k=5, scenes=names)
    ids = {r["name"]: (r["scene_id"], r["version"]) for r in catalog(fleet).to_pylist()}
    indexed = fleet.vectors.search_versions(fleet.vectors.spaces()[0]["model_id"], box,
                                            dict(ids[n] for n in names), k=5)
    # (the houses are copies: equal scores, whose order across scenes float noise decides)
    np.testing.assert_allclose(each["score"].to_numpy(), indexed["score"].to_numpy(), atol=1e-5)
    assert sorted(each["node_id"].to_pylist()) == sorted(indexed["node_id"].to_pylist())
    assert set(each["scene"].to_pylist()) <= set(names)
    labels = fleet.sql("SELECT s.name FROM objects o JOIN scenes s USING (scene_id) "
                       "WHERE o.label = 'piano'")
    assert labels.column("name").to_pylist() == ["house-3"]


def test_search_errors(fleet):
    with pytest.raises(InvalidArgument, match="dimensions"):
        search_scenes(fleet, vector=[1.0, 0.0], k=3)
    with pytest.raises(InvalidArgument, match="no scene named 'nope'"):
        search_scenes(fleet, vector=[1.0, 0, 0, 0], scenes=["nope"])
    with pytest.raises(InvalidArgument, match="k must"):
        search_scenes(fleet, vector=[1.0, 0, 0, 0], k=0)
