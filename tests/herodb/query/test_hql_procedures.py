"""CALL ground(...) and CALL path(...) give what Scene.ground / Scene.plan_path give."""
from __future__ import annotations

import math

import pytest

from herodb.errors import QueryError


def test_call_ground_yields_the_grounding(hql_db):
    text = "find the table in the kitchen"
    t = hql_db.query(f"CALL ground('{text}') YIELD object_id, room_id, score, room_label, rank")
    want = hql_db.scene("house").ground(text)
    assert t["object_id"].to_pylist() == [o.object_id for o in want.objects]
    assert t["score"].to_pylist() == pytest.approx([o.score for o in want.objects])
    assert t["rank"].to_pylist() == list(range(1, len(want.objects) + 1))
    assert set(t["room_label"].to_pylist()) <= {r.label for r in want.rooms}


def test_call_ground_then_match(hql_db):
    t = hql_db.query("CALL ground($q, {k_objects: 2}) YIELD object_id, rank "
                     "MATCH (o:Object {id: object_id})-[:IN]->(r:Room) "
                     "RETURN rank, o.label, r.label ORDER BY rank", {"q": "a box in the kitchen"})
    want = hql_db.scene("house").ground("a box in the kitchen", k_objects=2)
    assert t.num_rows == 2
    assert t["o.label"].to_pylist() == [o.label for o in want.objects]


def test_call_path_yields_the_plan(hql_db):
    t = hql_db.query("CALL path(30, 37, {interactive: true, max_interactions: 2}) "
                     "YIELD reachable, length, cost, node_ids, moved, interactions")
    want = hql_db.scene("house").plan_path(30, 37, interactive=True, max_interactions=2)
    (row,) = t.to_pylist()
    assert row["reachable"] and want.reachable
    assert math.isclose(row["length"], want.length) and math.isclose(row["cost"], want.cost)
    assert row["node_ids"] == list(want.node_ids) and 50 in row["node_ids"]
    assert row["moved"] == [23] and row["interactions"][0]["label"] == "carton"


def test_call_path_static_baseline_is_unreachable_through_the_carton(hql_db):
    (row,) = hql_db.query("CALL path(30, 37, {interactive: false}) YIELD reachable, length "
                          "RETURN reachable, length").to_pylist()
    assert row["reachable"] is False and math.isinf(row["length"])


def test_call_errors(hql_db):
    with pytest.raises(QueryError, match="did you mean path"):
        hql_db.query("CALL paht(30, 37)")
    with pytest.raises(QueryError, match="yields no column 'lenght'; did you mean length"):
        hql_db.query("CALL path(30, 37) YIELD lenght")
    with pytest.raises(QueryError, match="literals or \\$parameters"):
        hql_db.query("MATCH (n:NavNode) CALL path(n, 37) YIELD length RETURN length")
    with pytest.raises(QueryError, match="unknown ground\\(\\) option"):
        hql_db.query("CALL ground('the bed', {k: 3})")
