"""Compiled HQL is reused per (text, parameter types), and the scene's version is looked up
again after a commit: a cached query still sees new versions and new parameter values."""
from __future__ import annotations

import herodb
from herodb.query import executor, parse
from herodb.query.compiler import compile_query
from hql_fixtures import toy_house

LABELED = "MATCH (o:Object) WHERE o.label = $l RETURN o.id AS id ORDER BY id"
COUNT = "MATCH (o:Object) RETURN count(o) AS n"


def test_compiling_leaves_the_tree_as_it_was():
    text = ("MATCH (r:Room)-[:CONTAINS]->(o:Object) WHERE o.label = $l WITH r, count(o) AS n "
            "MATCH (r)-[:ADJACENT]-(q:Room) RETURN r.label, n, collect(q.label) ORDER BY n")
    tree = parse(text)
    before = repr(tree)
    one = compile_query(tree, {"l": "box"}, text)
    assert repr(tree) == before
    assert compile_query(tree, {"l": "box"}, text).sql == one.sql


def test_a_cached_compile_takes_new_parameter_values(hql_db):
    boxes = hql_db.query(LABELED, {"l": "box"})["id"].to_pylist()
    tables = hql_db.query(LABELED, {"l": "table"})["id"].to_pylist()
    truth = {label: hql_db.sql("SELECT object_id FROM objects WHERE label = ? ORDER BY 1",
                               params=[label])["object_id"].to_pylist()
             for label in ("box", "table")}
    assert boxes == truth["box"] and tables == truth["table"] and boxes != tables
    _, first = executor._COMPILES.get(LABELED, {"l": "box"})
    _, second = executor._COMPILES.get(LABELED, {"l": "table"})
    assert first.sql is second.sql                           # one compile, two bindings
    (slot,) = first.slots["l"]
    assert (first.params[slot], second.params[slot]) == ("box", "table")
    assert "box" not in first.sql and "table" not in second.sql


def test_a_parameter_of_another_type_compiles_again(hql_db):
    assert hql_db.query(LABELED, {"l": None}).num_rows == 0   # `= NULL` matches nothing
    assert hql_db.query(LABELED, {"l": "box"}).num_rows > 0


def test_a_structural_parameter_is_not_reused_across_values(hql_db):
    text = "MATCH (o:Object) RETURN o.id AS id ORDER BY id LIMIT $k"
    assert hql_db.query(text, {"k": 2}).num_rows == 2
    assert hql_db.query(text, {"k": 3}).num_rows == 3


def test_a_cached_query_sees_the_version_committed_after_it(tmp_path):
    db = herodb.open(tmp_path / "db")
    db.write_scene("house", toy_house())
    before = db.query(COUNT)["n"][0].as_py()
    boxes = db.query(LABELED, {"l": "box"}).num_rows
    db.write_scene("house", toy_house(n_extra_objects=30))
    assert db.query(COUNT)["n"][0].as_py() == before + 30
    truth = db.sql("SELECT count(*) AS n FROM objects WHERE label = 'box'")["n"][0].as_py()
    assert db.query(LABELED, {"l": "box"}).num_rows == truth > boxes
    old = db.query("USE SCENE 'house' VERSION 1 " + COUNT)["n"][0].as_py()
    assert old == before
    db.close()


def test_a_commit_through_another_handle_is_seen(tmp_path):
    one = herodb.open(tmp_path / "db")
    one.write_scene("house", toy_house())
    before = one.query(COUNT)["n"][0].as_py()
    two = herodb.open(tmp_path / "db")
    two.write_scene("house", toy_house(n_extra_objects=30))
    assert one.query(COUNT)["n"][0].as_py() == before + 30
    two.close()
    one.close()
