"""Property tests: whatever the text, HQL answers rows or a project error; valid queries run;
string literals are data, never code."""
from __future__ import annotations

import pyarrow as pa
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from herodb.errors import HeroDBError

SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])
TOKENS = ["MATCH", "OPTIONAL", "WHERE", "RETURN", "WITH", "CALL", "YIELD", "ORDER BY", "LIMIT",
          "SKIP", "DISTINCT", "AS", "AND", "OR", "NOT", "IN", "IS", "NULL", "STARTS WITH",
          "CONTAINS", "EXPLAIN", "USE SCENE", "VERSION", "(", ")", "[", "]", "{", "}", ":", ",",
          ".", "-", "->", "<-", "*", "..", "=", "<>", "<", ">=", "+", "/", "%", "$p", "n", "m",
          "Room", "Object", "NavNode", "Floor", "Building", "NAV", "CONTAINS", "IN", "PASSES",
          "ADJACENT", "label", "id", "x", "1", "2.5", "'a'", '"b"', "true", "count", "similarity",
          "distance", "ground", "path", "collect", "house", "''", "'\\'", ";", "DROP", "--"]


def hql_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def run(db, text: str, params: dict | None = None):
    try:
        return db.query(text, params, max_rows=2_000, timeout=5.0)
    except HeroDBError as exc:
        return exc


@SETTINGS
@given(st.lists(st.sampled_from(TOKENS), min_size=1, max_size=18))
def test_random_token_sequences_answer_rows_or_a_project_error(hql_db, tokens):
    out = run(hql_db, " ".join(tokens), {"p": 1})
    assert isinstance(out, (pa.Table, HeroDBError))


@SETTINGS
@given(st.text(max_size=60))
def test_random_text_answers_rows_or_a_project_error(hql_db, text):
    assert isinstance(run(hql_db, text), (pa.Table, HeroDBError))


@SETTINGS
@given(st.text(max_size=40))
def test_string_literals_are_data(hql_db, s):
    s = s.replace("\0", "")
    t = hql_db.query(f"RETURN {hql_string(s)} AS s")
    assert t["s"].to_pylist() == [s]
    hql = hql_db.query(f"MATCH (o:Object) WHERE o.label = {hql_string(s)} RETURN count(*) AS n")
    sql = hql_db.sql("SELECT count(*) AS n FROM objects WHERE label = ?", params=[s])
    assert hql["n"].to_pylist() == sql["n"].to_pylist()


@SETTINGS
@given(st.sampled_from(["' OR 1=1 --", "bed'; DROP TABLE store.objects; --", "\\' OR '1'='1",
                        "\" OR \"\"=\"", "$scene", "bed", "x\\", "'; CALL path(1, 2) --"]))
def test_injection_attempts_match_nothing_but_themselves(hql_db, s):
    t = hql_db.query(f"MATCH (o:Object) WHERE o.label = {hql_string(s)} RETURN o.id")
    want = hql_db.sql("SELECT object_id FROM objects WHERE label = ?", params=[s])
    assert t["o.id"].to_pylist() == want["object_id"].to_pylist()
    assert hql_db.sql("SELECT count(*) AS n FROM objects")["n"].to_pylist()[0] > 0


# -- random valid queries -----------------------------------------------------------------------
_PROPS = {"Object": [("label", "s"), ("n_points", "n"), ("movable", "b"), ("room_id", "n")],
          "Room": [("label", "s"), ("area", "n"), ("floor_id", "n")],
          "NavNode": [("x", "n"), ("kind", "s"), ("clearance", "n")]}
_LIT = {"s": st.text(max_size=8).map(lambda s: hql_string(s.replace("\0", ""))),
        "n": st.one_of(st.integers(-5, 900).map(str),
                       st.floats(-10, 10, allow_nan=False).map(lambda f: f"{f:.3f}")),
        "b": st.sampled_from(["true", "false"])}
_OPS = {"s": ["=", "<>", "STARTS WITH", "CONTAINS", "<"], "n": ["=", "<", ">=", "<>"],
        "b": ["=", "<>"]}


@st.composite
def valid_query(draw) -> str:
    label = draw(st.sampled_from(list(_PROPS)))
    prop, kind = draw(st.sampled_from(_PROPS[label]))
    cond = f"n.{prop} {draw(st.sampled_from(_OPS[kind]))} {draw(_LIT[kind])}"
    if draw(st.booleans()):
        cond = f"NOT ({cond}) OR n.{prop} IS NULL"
    match = f"MATCH (n:{label})"
    if label == "Room" and draw(st.booleans()):
        match += "-[:CONTAINS]->(m:Object)"
    elif label == "NavNode" and draw(st.booleans()):
        match += f"-[:NAV*1..{draw(st.integers(1, 4))}]-(m)"
    else:
        match += ", (m:Object)" if draw(st.booleans()) else "-[:IN]->(m)" \
            if label == "Object" else ""
    ret = draw(st.sampled_from([f"n.{prop}", f"count(*) AS c", f"DISTINCT n.{prop}",
                                f"n.id AS id, n.{prop} AS v ORDER BY v DESC, id"]))
    limit = f" LIMIT {draw(st.integers(0, 20))}" if draw(st.booleans()) else ""
    return f"{match} WHERE {cond} RETURN {ret}{limit}"


@SETTINGS
@given(valid_query())
def test_random_valid_queries_run(hql_db, text):
    t = hql_db.query(text)
    assert isinstance(t, pa.Table)


@SETTINGS
@given(st.text(max_size=30), st.text(max_size=30), st.integers(0, 2**40))
def test_the_sql_does_not_depend_on_literal_values(hql_db, a, b, n):
    from herodb.query import compile_text
    q = "MATCH (o:Object) WHERE o.label = {} OR o.caption CONTAINS {} RETURN o.id, {} AS k"
    one = compile_text(q.format(hql_string(a), hql_string(b), n))
    two = compile_text(q.format(hql_string("x"), hql_string("y"), 0))
    assert one.sql == two.sql
    assert [v for v in one.params.values() if isinstance(v, str)] == [a, b]


def test_parameter_values_of_other_types(hql_db):
    import numpy as np
    t = hql_db.query("MATCH (o:Object) WHERE o.id IN $ids AND o.n_points > $n RETURN o.id",
                     {"ids": np.array([20, 22]), "n": np.int64(100)})
    assert sorted(t["o.id"].to_pylist()) == [20, 22]
    out = run(hql_db, "RETURN $x AS x", {"x": 2 ** 70})
    assert isinstance(out, (pa.Table, HeroDBError))
    assert isinstance(run(hql_db, "RETURN $x AS x", {"x": object()}), HeroDBError)
