"""USE SCENES *: one HQL statement over every scene's current version; scene() names the
scene of a row. Checked against the same query run scene by scene."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import herodb
from herodb.errors import QueryError
from hql_fixtures import toy_house

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def fleet(tmp_path_factory, shared_data):
    """Three real MP3D navigation graphs, a toy house with two versions, one without
    extras."""
    path = tmp_path_factory.mktemp("fleet") / "db"
    db = herodb.open(path)
    graphs = sorted((shared_data / "mp3d-connectivity" / "connectivity").glob("*.json"))[:3]
    for g in graphs:
        db.ingest(g, g.name.split("_")[0], format="mp3d-connectivity")
    db.write_scene("house", toy_house())
    db.write_scene("house", toy_house(n_extra_objects=12))
    db.write_scene("small", toy_house())
    yield db
    db.close()


PER_SCENE = [
    "MATCH (o:Object) RETURN scene() AS s, o.label AS label, count(*) AS n",
    "MATCH (n) RETURN scene() AS s, n.layer AS layer, count(*) AS n",
    "MATCH (r:Room)-[:CONTAINS]->(o:Object {label: 'box'}) RETURN scene() AS s, r.id, o.id",
    "MATCH (a:NavNode)-[:NAV]-(b:NavNode) WHERE a.id < b.id RETURN scene() AS s, count(*) AS n",
    "MATCH (a:NavNode)-[:NAV]-(b)-[:NAV]-(c) RETURN scene() AS s, count(*) AS n, "
    "count(DISTINCT c) AS far",
    "MATCH (a:NavNode)-[r:NAV*1..3]-(b:NavNode) WHERE a.id < 40 "
    "RETURN scene() AS s, a.id, b.id, r.hops",
    "MATCH (a:NavNode)-[r:NAV*0..2]-(b:NavNode {id: 33}) RETURN scene() AS s, a.id, r.hops",
    "MATCH (x)-[:CONTAINS]->(y) RETURN scene() AS s, x.layer, y.layer, count(*) AS n",
    "MATCH (f:Floor)-[r:CONTAINS*1..2]->(x) RETURN scene() AS s, x.id, r.hops",
    "MATCH (r:Room)-[:CONTAINS]->(o) WITH r, count(o) AS n WHERE n > 2 "
    "MATCH (r)-[:ADJACENT]-(x:Room) RETURN scene() AS s, r.label, n, x.label",
    "MATCH (r:Room) OPTIONAL MATCH (r)-[:CONTAINS]->(o:Object {label: 'bed'}) "
    "RETURN scene() AS s, r.id, o.id",
    "MATCH (n:NavNode)-[:PASSES]->(o:Object) RETURN scene() AS s, n.id, o.label",
    "MATCH (o:Object) WITH DISTINCT o.label AS l RETURN scene() AS s, l",
]


def _rows(table) -> list:
    return sorted(table.to_pylist(), key=repr)


@pytest.mark.parametrize("text", PER_SCENE)
def test_all_scenes_is_the_union_of_each_scene(fleet, text):
    names = [s.name for s in fleet.scenes()]
    assert len(names) == 5
    each = [r for name in names
            for r in fleet.query(f"USE SCENE '{name}' {text}").to_pylist()]
    assert _rows(fleet.query(f"USE SCENES * {text}")) == sorted(each, key=repr)


def test_aggregates_across_scenes(fleet):
    current = fleet.query("USE SCENES * MATCH (o:Object) RETURN count(*) AS n, "
                          "count(DISTINCT o) AS nodes, count(DISTINCT o.id) AS ids")
    # house v2: 4 + 12 objects, small: the same 4 (ids repeat); the MP3D graphs have none
    assert current.to_pylist() == [{"n": 20, "nodes": 20, "ids": 16}]
    nav = sum(len(fleet.scene(s.name).table("navnodes")) for s in fleet.scenes())
    got = fleet.query("USE SCENES * MATCH (n:NavNode) RETURN count(*) AS n")
    assert got.column("n").to_pylist() == [nav]


def test_which_scenes_have_a_bed(fleet):
    t = fleet.query("USE SCENES * MATCH (o:Object {label: 'bed'}) "
                    "RETURN scene() AS scene, count(*) AS beds ORDER BY scene")
    assert t.to_pylist() == [{"scene": "house", "beds": 1}, {"scene": "small", "beds": 1}]


def test_scene_names_the_one_scene_too(fleet):
    t = fleet.query("USE SCENE small MATCH (b:Building) RETURN scene() AS s, b.name")
    assert t.to_pylist() == [{"s": "small", "b.name": "house"}]


@pytest.mark.parametrize("text,what", [
    ("USE SCENES * CALL path(30, 37) YIELD reachable RETURN reachable", "CALL path"),
    ("USE SCENES * MATCH (o:Object) RETURN similarity(o, 'a box') AS s", "similarity"),
])
def test_one_scene_procedures_are_refused(fleet, text, what):
    with pytest.raises(QueryError, match=f"{what}.*USE SCENES"):
        fleet.query(text)


def test_all_scenes_of_an_empty_database(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        t = db.query("USE SCENES * MATCH (o:Object) RETURN count(*) AS n")
        assert t.to_pylist() == [{"n": 0}]


def test_all_scenes_from_the_command_line(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", toy_house(n_extra_objects=12))
        db.write_scene("small", toy_house())
    env = dict(os.environ, PYTHONPATH=f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    out = subprocess.run(
        [sys.executable, "-m", "herodb.cli", "query", "--db", str(tmp_path / "db"),
         "USE SCENES * MATCH (o:Object {label: $l}) RETURN scene() AS scene, count(*) AS n "
         "ORDER BY scene", "--param", "l=box", "--format", "json"],
        capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == [{"scene": "house", "n": 6}]
