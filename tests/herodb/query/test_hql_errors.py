"""Errors a person can act on: where (line, column, caret), what was expected, what was meant."""
from __future__ import annotations

import pytest

from herodb.errors import (DeadlineExceeded, InvalidArgument, NotFound, QueryError,
                           ResourceExhausted)
from herodb.query import parse


def error(db, text: str, params: dict | None = None) -> QueryError:
    with pytest.raises(QueryError) as info:
        db.query(text, params)
    return info.value


def test_syntax_error_has_line_column_and_caret(hql_db):
    e = error(hql_db, "MATCH (r:Room)\nWHERE r.area >\nRETURN r")
    assert (e.line, e.column) == (3, 1)
    assert e.snippet == "  RETURN r\n  ^"
    assert "unexpected 'RETURN'" in str(e) and "a number" in str(e)


def test_unexpected_character_and_end(hql_db):
    e = error(hql_db, "MATCH (r:Room) RETURN r.area # 2")
    assert (e.line, e.column) == (1, 30) and "character '#'" in str(e)
    e = error(hql_db, "MATCH (r:Room")
    assert "end of the query" in str(e) and e.column == 14


@pytest.mark.parametrize("text, fragment", [
    ("MATCH (r:Rooom) RETURN r", "unknown label 'Rooom'; did you mean Room?"),
    ("MATCH (n:navnode) RETURN n", "did you mean NavNode?"),
    ("MATCH (r:Room)-[:CONTAIN]->(o) RETURN o", "did you mean CONTAINS?"),
    ("MATCH (a:NavNode)-[:NAVV]-(b) RETURN b", "did you mean NAV?"),
    ("MATCH (o:Object) RETURN o.lable", "Object has no property 'lable'; did you mean label"),
    ("MATCH (o:Object {moveable: true}) RETURN o", "did you mean movable"),
    ("MATCH (n:NavNode)-[r:NAV]-(m) RETURN r.lenght", "did you mean length?"),
    ("MATCH (o:Object) RETURN distanse(o, o)", "did you mean distance?"),
    ("MATCH (o:Object) RETURN p.label", "unknown variable 'p'"),
])
def test_did_you_mean(hql_db, text, fragment):
    assert fragment in str(error(hql_db, text))


@pytest.mark.parametrize("text, fragment", [
    ("MATCH (o:Object) WHERE o.label > 3 RETURN o", "`o.label > 3`: cannot compare a string"),
    ("MATCH (o:Object) RETURN o.label * 2", "`o.label * 2`: * needs numbers; `o.label` is a"),
    ("MATCH (o:Object) WHERE o.n_points RETURN o", "`o.n_points`: a WHERE condition"),
    ("MATCH (o:Object) WHERE o.label STARTS WITH 1 RETURN o", "STARTS WITH works on strings"),
    ("MATCH (f:Floor) RETURN distance(f, [0, 0, 0])", "a Floor has no position"),
    ("MATCH (o:Object) RETURN similarity(o, 3)", "similarity() compares with a non-empty text"),
    ("MATCH (o:Object) WHERE count(o) > 1 RETURN o", "aggregates belong in RETURN or WITH"),
    ("MATCH (o:Object) RETURN o.label, count(*) ORDER BY o.n_points", "ORDER BY uses the"),
    ("MATCH (o:Object) WITH o.label RETURN 1", "name this WITH item"),
    ("MATCH (o:Object) RETURN o LIMIT -1", "LIMIT takes a non-negative integer, got -1"),
    ("MATCH (o:Object) RETURN o LIMIT 'x'", "LIMIT takes a non-negative integer"),
    ("MATCH (r:Room)-[:CONTAINS]->(f:Floor) RETURN f", "(Room)-[:CONTAINS]->(Floor) never"),
    ("MATCH (r:NavNode)-[:NAV*1..99]-(s) RETURN s", "hops must satisfy"),
    ("MATCH (r:Room)-[:NAV]-(s) RETURN s", "(Room)-[:NAV]-() never matches"),
    ("MATCH (r:Room)-->(s) RETURN s", "give the relationship a type"),
    ("MATCH (o:Object) RETURN o.label, o.label", "two columns are named 'o.label'"),
    ("MATCH (o:Object)", "a query ends with RETURN"),
    ("MATCH (o:Object) RETURN o MATCH (p:Object) RETURN p", "RETURN ends a query"),
    ("MATCH (o:Object) WHERE o.label = $x RETURN o", "parameter $x has no value"),
])
def test_semantic_errors_name_the_expression(hql_db, text, fragment):
    assert fragment in str(error(hql_db, text))


def test_semantic_error_points_at_the_expression(hql_db):
    e = error(hql_db, "MATCH (o:Object)\nRETURN o.id, o.label + 1 AS x")
    assert (e.line, e.column) == (2, 14) and e.snippet.endswith("^")


def test_errors_are_invalid_arguments_and_limits_hold(hql_db):
    assert issubclass(QueryError, InvalidArgument)
    with pytest.raises(NotFound):
        hql_db.query("USE SCENE nowhere MATCH (o:Object) RETURN o")
    with pytest.raises(NotFound):
        hql_db.query("USE SCENE house VERSION 9 MATCH (o:Object) RETURN o")
    with pytest.raises(ResourceExhausted):
        hql_db.query("MATCH (o:Object), (p:Object) RETURN o.id, p.id", max_rows=10)
    with pytest.raises(DeadlineExceeded):      # the timeout covers the whole query
        hql_db.query("MATCH (o:Object) RETURN similarity(o, [1, 0, 0, 0])", timeout=1e-6)


def test_parse_is_pure_syntax():
    q = parse("EXPLAIN USE SCENE house MATCH (a)-[:NAV*2]-(b) RETURN b")
    assert q.explain and q.scene.value == "house"
    rel = q.clauses[0].patterns[0].rels[0]
    assert (rel.min_hops, rel.max_hops, rel.variable) == (2, 2, True)


def test_two_scenes_need_use_scene(tmp_path):
    import herodb
    from factories import small_house
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("a", small_house())
        db.write_scene("b", small_house(n_extra_objects=3))
        with pytest.raises(InvalidArgument, match="name a scene"):
            db.query("MATCH (o:Object) RETURN count(*) AS n")
        assert db.query("USE SCENE b MATCH (o:Object) RETURN count(*) AS n")["n"][0].as_py() \
            == 7


def test_passes_from_an_unlabelled_bound_node_is_a_clear_error(hql_db):
    e = error(hql_db, "MATCH (n) MATCH (n)-[:PASSES]->(o) RETURN n.id")
    assert "PASSES joins a NavNode" in str(e) and (e.line, e.column) == (1, 20)
    ok = hql_db.query("MATCH (n:NavNode) MATCH (n)-[:PASSES]->(o) RETURN n.id AS id")
    assert ok.column("id").to_pylist() == [50]
