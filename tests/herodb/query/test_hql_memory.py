"""The in-memory matcher (herodb.query.memory) against the compiled statement: the same rows
in the same Arrow schema on the toy house and on random navigation graphs, limits enforced,
and everything it does not answer left to SQL."""
from __future__ import annotations

import random

import pytest
from hypothesis import given

import herodb
from herodb.errors import DeadlineExceeded, InvalidArgument, ResourceExhausted
from herodb.model import Building, Edge, Floor, NavNode, SceneGraph
from herodb.query import memory
from hql_fixtures import toy_house
from test_hql_properties import SETTINGS, valid_query


def both(db, text: str, params: dict | None = None, ordered: bool = False):
    """Run `text` as SQL and in memory (refused if it is not planned); the same schema and
    rows (in order when `ordered`)."""
    sql = db.query(text, params or {}, engine="sql")
    mem = db.query(text, params or {}, engine="memory")
    assert mem.schema == sql.schema, text
    a, b = sql.to_pylist(), mem.to_pylist()
    if not ordered:
        a, b = sorted(a, key=repr), sorted(b, key=repr)
    assert b == a, text
    return mem


TOY_QUERIES = [
    "MATCH (o:Object) RETURN o.id, o.label",
    "MATCH (r:Room {label: 'kitchen'})-[:CONTAINS]->(o:Object) RETURN o.id, o.label",
    "MATCH (b:Building)-[:CONTAINS]->(:Floor)-[:CONTAINS]->(r)-[:CONTAINS]->(o) "
    "RETURN b.name, r.label, o.id",
    "MATCH (o:Object)-[:IN]->(r:Room) WHERE o.label STARTS WITH 'c' RETURN o.id, r.id",
    "MATCH (o:Object)-[:IN]-(r:Room) RETURN o.id, r.id",
    "MATCH (r:Room)-[:CONTAINS]-(o:Object) RETURN count(*)",
    "MATCH (x)-[:CONTAINS]->(y) RETURN x.id, y.id, y.layer",
    "MATCH (x)-[:IN]->(y) RETURN x.layer, y.layer, count(*)",
    "MATCH (x)-[:CONTAINS]-(y) RETURN x.id, y.id",
    "MATCH (a:NavNode)-[e:NAV]-(b:NavNode) RETURN a.id, b.id, e.kind, e.via_object",
    "MATCH (a:NavNode)-[e:NAV {kind: 'interacts'}]->(b) RETURN a.id, b.id, e.length",
    "MATCH (a:NavNode)<-[:NAV]-(b) RETURN a.id, b.id",
    "MATCH (a:NavNode {id: 30})-[:NAV]-(b)-[:NAV]-(c) RETURN b.id, c.id",
    "MATCH (a)-[:NAV]-(b)-[:NAV]-(a) RETURN a.id, b.id",
    "MATCH (a:NavNode)-[:NAV]-(b), (b)-[:NAV]-(c) RETURN a.id, c.id",
    "MATCH (a:NavNode)-[:NAV]-(b) MATCH (b)-[:NAV]-(c) RETURN a.id, c.id",
    "MATCH (n:NavNode)-[:PASSES]->(o:Object) RETURN n.id, o.label",
    "MATCH (o:Object)<-[:PASSES]-(n) RETURN n.id, o.id",
    "MATCH (n:NavNode)-[p:PASSES]-(o) RETURN n.id, o.id, p",
    "MATCH (a:NavNode {id: 30})-[r:NAV*1..8]-(b:NavNode) RETURN b.id, r.hops",
    "MATCH (a:NavNode {id: 30})-[r:NAV*0..2]-(m) RETURN m.id, r.hops",
    "MATCH (a:NavNode)-[r:NAV*2]-(b:NavNode {id: 33}) RETURN a.id, r.hops",
    "MATCH (a:NavNode)-[r:NAV*]-(b:NavNode) RETURN count(*), max(r.hops), min(r.hops)",
    "MATCH (a:NavNode)-[r:NAV*0..3]->(b) WHERE r.hops > 1 RETURN a.id, b.id, r.hops",
    "MATCH (b:Building)-[:CONTAINS*3]->(o) RETURN o.id",
    "MATCH (o:Object {id: 23})-[:IN*1..3]->(x) RETURN x.id, x.layer",
    "MATCH (f:Floor)-[r:CONTAINS*1..2]->(x) RETURN x.id, r.hops",
    "MATCH (x)<-[r:CONTAINS*1..2]-(f:Floor) RETURN x.id, r",
    "MATCH (x:Object)-[:IN*0..2]->(y) RETURN x.id, y.id",
    "MATCH (n) WHERE n.floor_id IS NULL RETURN n.id, n.layer",
    "MATCH (n) RETURN n",
    "MATCH (o:Object {id: 23}) RETURN o",
    "MATCH (a:NavNode)-[e:NAV]-(b) WHERE a.id = 33 RETURN e, b",
    "MATCH (a:NavNode {id: 30})-[r:NAV*1..3]-(b) RETURN r",
    "MATCH (o:Object) WHERE o.movability_score IS NOT NULL OR o.label IN ['bed', 'table'] "
    "RETURN o.id",
    "MATCH (o:Object) WHERE NOT o.movable AND o.n_points >= 300 RETURN o.id",
    "MATCH (o:Object) WHERE o.label CONTAINS 'ar' OR o.label ENDS WITH 'ox' "
    "RETURN o.label, count(*)",
    "MATCH (o:Object) WHERE 1 < o.id < 50 RETURN o.id",
    "MATCH (o:Object) WHERE o.movability_score > 0.5 RETURN o.id",
    "MATCH (o:Object) WHERE NOT (o.movability_score > 0.5) RETURN o.id",
    "MATCH (o:Object) WHERE o.movability_score > 0.5 OR o.movable RETURN o.id",
    "MATCH (o:Object) WHERE o.n_points > 2.5 AND o.centroid IS NOT NULL RETURN count(*)",
    "MATCH (o:Object) RETURN DISTINCT o.room_id",
    "MATCH (o:Object) RETURN DISTINCT o.label, o.movable",
    "MATCH (a:Object), (b:Object {id: 23}) WHERE a.room_id = b.room_id AND a <> b "
    "RETURN a.id",
    "MATCH (o:Object) RETURN count(DISTINCT o.label) AS labels, "
    "count(o.movability_score) AS scored, count(o) AS n",
    "MATCH (o:Object {label: 'nothing'}) RETURN count(*), min(o.id)",
    "MATCH (o:Object {label: 'nothing'}) RETURN o.label, count(*)",
    "MATCH (r1:Room)-[a:ADJACENT]-(r2:Room) RETURN r1.label, r2.label, a.kind, a",
    "MATCH (r:Room) WHERE id(r) = 10 RETURN r.label, r.centroid, r.polygon",
    "MATCH (o:Object) RETURN o.id, o.movable = true AS m, o.label IS NULL AS unlabelled",
    "MATCH (n:NavNode) WHERE n.object_id IS NULL RETURN n.kind, count(*)",
    "MATCH (n:NavNode), (o:Object {id: 23}) WHERE n.object_id = o.id RETURN n.id",
    "MATCH (r:Room)-[:CONTAINS]->(o:Object) RETURN r, count(o) AS n",
    "USE SCENE house VERSION 1 MATCH (o:Object) RETURN count(*)",
    "USE SCENE house MATCH (o:Object)-[:IN]->(r:Room)-[:IN]->(f:Floor) RETURN f.id, count(*)",
]

ORDERED_QUERIES = [
    "MATCH (o:Object {movable: true}) RETURN o.id ORDER BY o.id",
    "MATCH (r:Room)-[:CONTAINS]->(o:Object) RETURN r.label, count(*) AS n, "
    "min(o.n_points) AS lo, max(o.label) AS hi ORDER BY r.label",
    "MATCH (n) RETURN n.layer AS kind, count(n) AS n ORDER BY kind",
    "MATCH (o:Object) RETURN DISTINCT o.label ORDER BY o.label DESC",
    "MATCH (o:Object) RETURN o.id, o.movability_score ORDER BY o.movability_score DESC, o.id",
    "MATCH (o:Object) RETURN o.id ORDER BY o.movability_score, o.id SKIP 2 LIMIT 5",
    "MATCH (o:Object) RETURN o.id AS id ORDER BY o.n_points DESC, id DESC LIMIT 7",
    "MATCH (o:Object) RETURN o.label AS l, count(*) AS n ORDER BY n DESC, l",
]


@pytest.mark.parametrize("text", TOY_QUERIES)
def test_toy_house_queries_agree(hql_db, text):
    both(hql_db, text)


@pytest.mark.parametrize("text", ORDERED_QUERIES)
def test_ordered_queries_agree_in_order(hql_db, text):
    both(hql_db, text, ordered=True)


@pytest.mark.parametrize("text,params", [
    ("MATCH (o:Object) WHERE o.id IN $ids RETURN o.id", {"ids": [20, 23, 999]}),
    ("MATCH (o:Object) WHERE o.id IN $ids RETURN o.id", {"ids": [20.0, 22.5, None]}),
    ("MATCH (o:Object {label: $l}) RETURN count(*) AS n", {"l": "box"}),
    ("MATCH (o:Object {label: $l}) RETURN count(*) AS n", {"l": "chair"}),
    ("MATCH (o:Object) RETURN o.id ORDER BY o.id LIMIT $k", {"k": 3}),
    ("MATCH (a:NavNode {id: $id})-[r:NAV*1..4]-(b) RETURN b.id, r.hops", {"id": 34}),
    ("MATCH (a:NavNode {id: $id})-[:NAV]-(b) RETURN b.id", {"id": 31.0}),
    ("MATCH (a:NavNode {id: $id})-[:NAV]-(b) RETURN b.id", {"id": 31.5}),
    ("MATCH (a:NavNode {id: $id})-[:NAV]-(b) RETURN b.id", {"id": 12345}),
    ("MATCH (o:Object) WHERE o.movability_score < $s RETURN o.id", {"s": 1}),
])
def test_parameters_agree(hql_db, text, params):
    both(hql_db, text, params, ordered="ORDER BY" in text)


def test_a_cached_plan_takes_new_values(hql_db):
    text = "MATCH (a:NavNode {id: $id})-[:NAV]-(b) RETURN b.id AS id ORDER BY id"
    seen = [both(hql_db, text, {"id": i}, ordered=True).column("id").to_pylist()
            for i in (30, 33, 50)]
    assert seen == [[31], [32, 50], [33, 34]]


def test_auto_uses_memory_once_the_statement_ran(hql_db, monkeypatch):
    text = "MATCH (n:NavNode {id: 31})-[:NAV]-(m) RETURN m.id ORDER BY m.id"
    first = hql_db.query(text)                       # SQL, which fixes the schema
    calls = []
    run = memory.Plan.run
    monkeypatch.setattr(memory.Plan, "run", lambda *a, **k: calls.append(1) or run(*a, **k))
    again = hql_db.query(text)
    assert calls and again.equals(first)


@pytest.mark.parametrize("text", [
    "MATCH (r:Room) OPTIONAL MATCH (r)-[:CONTAINS]->(o:Object {label: 'bed'}) RETURN r.id, o.id",
    "MATCH (r:Room)-[:CONTAINS]->(o) WITH r, count(o) AS n RETURN r.id, n",
    "MATCH (o:Object) RETURN o.n_points * 2 AS d",
    "MATCH (o:Object) RETURN avg(o.n_points)",
    "MATCH (o:Object) RETURN collect(o.label)",
    "MATCH (o:Object) RETURN 1 AS one",
    "CALL path(30, 37) YIELD reachable RETURN reachable",
    "MATCH (o:Object) WHERE o.centroid = [1.0, 2.5, 0.9] RETURN o.id",
])
def test_what_memory_does_not_answer_runs_as_sql(hql_db, text):
    with pytest.raises(InvalidArgument, match="not answered in memory"):
        hql_db.query(text, engine="memory")
    hql_db.query(text)          # auto: the statement answers
    hql_db.query(text)


def test_unknown_engine_is_refused(hql_db):
    with pytest.raises(InvalidArgument, match="engine"):
        hql_db.query("MATCH (o:Object) RETURN count(*)", engine="kuzu")


def test_row_limit_holds_in_memory(hql_db):
    text = "MATCH (o:Object) RETURN o.id"
    hql_db.query(text, engine="sql")
    with pytest.raises(ResourceExhausted, match="more than 5 rows"):
        hql_db.query(text, engine="memory", max_rows=5)
    with pytest.raises(ResourceExhausted, match="more than 5 rows"):
        hql_db.query(text, max_rows=5)
    assert hql_db.query(text, engine="memory", max_rows=34).num_rows == 34


def test_timeout_holds_in_memory(hql_db):
    text = "MATCH (a:NavNode)-[:NAV]-(b)-[:NAV]-(c) RETURN count(*)"
    hql_db.query(text, engine="sql")
    with pytest.raises(DeadlineExceeded):
        hql_db.query(text, engine="memory", timeout=1e-9)


def test_past_the_budget_sql_answers(hql_db, monkeypatch):
    text = "MATCH (o:Object)-[:IN]->(r:Room) RETURN r.label, count(*) AS n"
    want = hql_db.query(text, engine="sql")
    monkeypatch.setattr(memory, "BUDGET", 10)
    with pytest.raises(InvalidArgument, match="more work"):
        hql_db.query(text, engine="memory")
    got = hql_db.query(text)
    assert sorted(got.to_pylist(), key=repr) == sorted(want.to_pylist(), key=repr)


def test_values_past_its_semantics_go_to_sql(hql_db):
    text = "MATCH (o:Object) WHERE o.n_points < $x RETURN count(*) AS n"
    both(hql_db, text, {"x": 100})
    nan = hql_db.query(text, {"x": float("nan")})
    assert nan.equals(hql_db.query(text, {"x": float("nan")}, engine="sql"))
    with pytest.raises(InvalidArgument, match="more work"):
        hql_db.query(text, {"x": float("nan")}, engine="memory")
    huge = {"x": 2**70}       # past 64 bits: the statement says what happens
    with pytest.raises(InvalidArgument):
        hql_db.query(text, huge, engine="memory")


def test_a_new_version_is_matched_from_its_own_snapshot(tmp_path):
    db = herodb.open(tmp_path / "db")
    db.write_scene("house", toy_house())
    text = "MATCH (o:Object) RETURN count(*) AS n"
    assert both(db, text).column("n").to_pylist() == [4]
    db.write_scene("house", toy_house(n_extra_objects=5))
    assert both(db, text).column("n").to_pylist() == [9]
    assert both(db, "USE SCENE house VERSION 1 " + text).column("n").to_pylist() == [4]
    db.close()


# -- random navigation graphs ---------------------------------------------------------------
def random_graph(rng: random.Random) -> SceneGraph:
    """A random nav graph: loops, parallel and reversed duplicate edges, stairs, isolated
    nodes."""
    g = SceneGraph(source="test:random_nav")
    g.buildings = [Building(1, "b")]
    g.floors = [Floor(2, 1, 0, 0.0, 3.0, "f0"), Floor(3, 1, 1, 3.0, 6.0, "f1")]
    n = rng.randint(5, 25)
    ids = [100 + i for i in range(n)]
    g.navnodes = [NavNode(i, rng.choice([2, 3]), rng.uniform(0, 9), rng.uniform(0, 9), 0.0)
                  for i in ids]
    for _ in range(rng.randint(0, 3 * n)):
        a, b = rng.choice(ids), rng.choice(ids)
        g.edges.append(Edge(a, b, rng.choice(["nav", "nav", "stairs"]),
                            length=round(rng.uniform(0.5, 3), 2)))
    return g


RANDOM_QUERIES = [
    ("MATCH (a:NavNode {id: $a})-[:NAV]-(b) RETURN b.id", False),
    ("MATCH (a:NavNode {id: $a})-[e:NAV]->(b) RETURN b.id, e.kind, e.length", False),
    ("MATCH (a:NavNode {id: $a})-[:NAV]-(b)-[:NAV]-(c) RETURN b.id, c.id", False),
    ("MATCH (a:NavNode {id: $a})-[:NAV]-(b)-[:NAV]-(c) WHERE c.id <> $a "
     "RETURN count(DISTINCT c) AS n", False),
    ("MATCH (a:NavNode {id: $a})-[r:NAV*{lo}..{hi}]-(b:NavNode) RETURN b.id, r.hops", False),
    ("MATCH (a:NavNode)-[r:NAV*{lo}..{hi}]-(b:NavNode {id: $a}) RETURN a.id, r.hops", False),
    ("MATCH (a:NavNode)-[r:NAV*{lo}..{hi}]-(b:NavNode) WHERE a.floor_id = 2 "
     "RETURN a.id, b.id, r.hops", False),
    ("MATCH (a)-[:NAV]-(b)-[:NAV]-(c)-[:NAV]-(a) RETURN count(*) AS n", False),
    ("MATCH (a:NavNode)-[:NAV]-(b)-[:NAV]-(a) RETURN a.id, b.id", False),
    ("MATCH (a:NavNode {id: $a})-[e:NAV]-(b) WHERE e.kind = 'stairs' OR b.floor_id <> "
     "a.floor_id RETURN b.id, e.kind", False),
    ("MATCH (a:NavNode)-[:NAV]-(b:NavNode) WHERE a.id < b.id RETURN a.id AS id, count(*) AS d "
     "ORDER BY d DESC, id LIMIT 5", True),
    ("MATCH (a:NavNode {id: $a}), (b:NavNode {id: $b}) MATCH (a)-[r:NAV*0..{hi}]-(b) "
     "RETURN r.hops", False),
    ("MATCH (f:Floor)-[:CONTAINS]->(r) RETURN count(*)", False),
]


@pytest.mark.parametrize("seed", range(6))
def test_random_nav_graphs_agree(tmp_path, seed):
    rng = random.Random(seed)
    db = herodb.open(tmp_path / "db")
    graph = random_graph(rng)
    db.write_scene("g", graph)
    ids = [n.id for n in graph.navnodes]
    for text, ordered in RANDOM_QUERIES:
        for _ in range(3):
            lo = rng.randint(0, 3)
            q = text.replace("{lo}", str(lo)).replace("{hi}", str(rng.randint(lo, 6)))
            params = {k: rng.choice(ids) for k in ("a", "b") if f"${k}" in q}
            both(db, q, params, ordered=ordered)
    db.close()


def test_zero_hops_is_the_start_node_only(hql_db):
    """*0..0 is each start node itself (the statement once gave its neighbours too)."""
    text = "MATCH (a:NavNode {id: 30})-[r:NAV*0..0]-(b) RETURN b.id AS id, r.hops AS hops"
    assert both(hql_db, text).to_pylist() == [{"id": 30, "hops": 0}]


@SETTINGS
@given(valid_query())
def test_random_valid_queries_agree(hql_db, text):
    """Generated queries: a LIMIT without a total ORDER BY may keep any rows (then only the
    count is compared)."""
    total = "ORDER BY v DESC, id" in text
    if " LIMIT " in text and not total:
        sql = hql_db.query(text, engine="sql")
        assert hql_db.query(text, engine="memory").num_rows == sql.num_rows
    else:
        both(hql_db, text, ordered=total)


def test_a_layer_past_the_table_cap_stays_in_sql(tmp_path, monkeypatch):
    monkeypatch.setattr(memory, "MAX_TABLE", 20)     # the toy house v2 has 34 objects
    db = herodb.open(tmp_path / "db")
    db.write_scene("house", toy_house(n_extra_objects=30))
    text = "MATCH (o:Object {id: 23}) RETURN o.label AS l"
    assert db.query(text).to_pylist() == db.query(text).to_pylist() == [{"l": "carton"}]
    with pytest.raises(InvalidArgument, match="more work"):
        db.query(text, engine="memory")
    both(db, "MATCH (n:NavNode) WHERE n.x > 3 RETURN n.id")      # 9 nav nodes: in memory
    with pytest.raises(InvalidArgument, match="more work"):         # 46 edges: not
        db.query("MATCH (a:NavNode {id: 30})-[:NAV]-(b) RETURN b.id", engine="memory")
    db.close()
