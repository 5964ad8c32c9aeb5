"""Every HQL construct against the hand-written SQL that means the same, row for row, on the
fixture house (current version: small_house with 30 extra objects)."""
from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

from hql_fixtures import ToyAxes


def rows(table) -> list[tuple]:
    """Rows as tuples, by position (SQL results may repeat a column name)."""
    return list(zip(*(c.to_pylist() for c in table.columns)))


def _norm(v):
    if isinstance(v, float):
        return round(v, 9)
    if isinstance(v, list):
        return tuple(_norm(x) for x in v)
    if isinstance(v, dict):
        return tuple((k, _norm(x)) for k, x in v.items())
    return v


def same(db, hql: str, sql: str, params: dict | None = None, ordered: bool = False,
         sql_params: list | None = None) -> list[tuple]:
    got = [tuple(_norm(v) for v in r) for r in rows(db.query(hql, params))]
    want = [tuple(_norm(v) for v in r) for r in rows(db.sql(sql, params=sql_params))]
    if not ordered:
        got, want = sorted(got, key=repr), sorted(want, key=repr)
    assert got == want
    assert got, "a comparison on no rows proves nothing"
    return got


# -- nodes, property maps, hierarchy ------------------------------------------------------------
def test_label_scan_with_property_map(hql_db):
    same(hql_db, "MATCH (o:Object {movable: true}) RETURN o.id, o.label",
         "SELECT object_id, label FROM objects WHERE movable")


def test_contains_one_hop_matches_parent_ids(hql_db):
    sql = ("SELECT r.label, o.object_id FROM rooms r JOIN objects o ON o.room_id = r.room_id")
    same(hql_db, "MATCH (r:Room)-[:CONTAINS]->(o:Object) RETURN r.label, o.id", sql)
    same(hql_db, "MATCH (o:Object)<-[:CONTAINS]-(r:Room) RETURN r.label, o.id", sql)
    same(hql_db, "MATCH (o:Object)-[:IN]->(r:Room) RETURN r.label, o.id", sql)
    same(hql_db, "MATCH (r:Room)<-[:IN]-(o) RETURN r.label, o.id", sql)     # o inferred


def test_contains_between_open_labels_uses_the_edges(hql_db):
    same(hql_db, "MATCH (a)-[:CONTAINS]->(b) RETURN a.id, b.id, b.layer",
         "SELECT building_id, floor_id, 'floor' FROM floors UNION ALL "
         "SELECT floor_id, room_id, 'room' FROM rooms UNION ALL "
         "SELECT room_id, object_id, 'object' FROM objects")


def test_a_hierarchy_edge_is_used_once_per_match(hql_db):
    t = hql_db.query("MATCH (r:Room)-[:CONTAINS]->(o:Object)<-[:CONTAINS]-(r2:Room) "
                     "RETURN count(*) AS n")
    assert t["n"].to_pylist() == [0]


def test_three_hop_hierarchy_with_aggregate(hql_db):
    same(hql_db, "MATCH (b:Building)-[:CONTAINS]->(f:Floor)-[:CONTAINS]->(r:Room)"
                 "-[:CONTAINS]->(o:Object) RETURN b.name, f.id, r.label, count(o) AS n",
         "SELECT b.name, f.floor_id, r.label, count(*) FROM buildings b "
         "JOIN floors f ON f.building_id = b.building_id JOIN rooms r ON r.floor_id = f.floor_id "
         "JOIN objects o ON o.room_id = r.room_id GROUP BY ALL")


def test_unlabelled_node_is_any_layer(hql_db):
    same(hql_db, "MATCH (x) RETURN x.layer, count(*) AS n",
         "SELECT layer, count(*) FROM nodes GROUP BY layer")


def test_variable_length_contains(hql_db):
    same(hql_db, "MATCH (b:Building)-[:CONTAINS*3]->(o) RETURN o.id",
         "SELECT object_id FROM objects")
    same(hql_db, "MATCH (o:Object {id: 23})-[:IN*1..3]->(x) RETURN x.id, x.layer",
         "SELECT 10, 'room' UNION ALL SELECT 2, 'floor' UNION ALL SELECT 1, 'building'")
    # the walk starts from the end with known ids (here the head), whatever the arrow says
    same(hql_db, "MATCH (x)-[r:IN*1..3]->(b:Building {id: 1}) RETURN x.id, r.hops",
         "SELECT floor_id, 1 FROM floors UNION ALL SELECT room_id, 2 FROM rooms "
         "UNION ALL SELECT object_id, 3 FROM objects")


# -- navigation -------------------------------------------------------------------------------
def test_nav_one_hop_is_undirected(hql_db):
    same(hql_db, "MATCH (a:NavNode {id: 33})-[r:NAV]-(b) RETURN b.id, r.kind",
         "SELECT dst, kind FROM edges WHERE src = 33 AND kind IN ('nav', 'stairs', 'interacts') "
         "UNION ALL SELECT src, kind FROM edges WHERE dst = 33 AND kind IN "
         "('nav', 'stairs', 'interacts')")


def test_nav_relationship_used_once_per_match(hql_db):
    got = same(hql_db, "MATCH (a:NavNode {id: 31})-[:NAV]-(b)-[:NAV]-(c) RETURN b.id, c.id",
               "WITH u AS (SELECT src a, dst b FROM edges WHERE kind IN ('nav','interacts') "
               "UNION ALL SELECT dst, src FROM edges WHERE kind IN ('nav','interacts')) "
               "SELECT x.b AS mid, y.b AS far FROM u x JOIN u y ON y.a = x.b "
               "WHERE x.a = 31 AND y.b <> 31")
    assert (30, 31) not in got


def test_variable_length_nav_is_shortest_hops(hql_db):
    hql = ("MATCH (a:NavNode {id: 30})-[r:NAV*1..4]-(b:NavNode) RETURN b.id, r.hops "
           "ORDER BY b.id")
    sql = """WITH RECURSIVE u AS (
          SELECT src a, dst b FROM edges WHERE kind IN ('nav', 'stairs', 'interacts')
          UNION ALL SELECT dst, src FROM edges WHERE kind IN ('nav', 'stairs', 'interacts')),
        walk(n, d) AS (SELECT 30, 0 UNION SELECT u.b, walk.d + 1 FROM walk JOIN u
                       ON u.a = walk.n WHERE walk.d < 4)
        SELECT n, min(d) FROM walk WHERE n <> 30 GROUP BY n ORDER BY n"""
    got = same(hql_db, hql, sql, ordered=True)
    edges = hql_db.sql("SELECT src, dst FROM edges WHERE kind IN ('nav', 'interacts')")
    g = nx.Graph(list(zip(edges["src"].to_pylist(), edges["dst"].to_pylist())))
    hops = nx.single_source_shortest_path_length(g, 30, cutoff=4)
    assert got == sorted((n, d) for n, d in hops.items() if n != 30)


def test_variable_length_from_a_with_binding(hql_db):
    a = hql_db.query("MATCH (a:NavNode {id: 30})-[r:NAV*1..4]-(b) RETURN b.id, r.hops")
    b = hql_db.query("MATCH (a:NavNode) WHERE a.id = 30 WITH a "
                     "MATCH (a)-[r:NAV*1..4]-(b) RETURN b.id, r.hops")
    assert sorted(rows(a)) == sorted(rows(b)) == [(31, 1), (32, 2), (33, 3), (50, 4)]


def test_variable_length_zero_hops_includes_the_start(hql_db):
    got = rows(hql_db.query("MATCH (a:NavNode {id: 30})-[r:NAV*0..1]-(b) RETURN b.id, r.hops "
                            "ORDER BY r.hops, b.id"))
    assert got == [(30, 0), (31, 1)]


def test_passes_joins_interactive_node_to_its_obstacle(hql_db):
    same(hql_db, "MATCH (n:NavNode)-[:PASSES]->(o:Object) RETURN n.id, o.label, o.movable",
         "SELECT n.navnode_id, o.label, o.movable FROM navnodes n JOIN objects o "
         "ON o.object_id = n.object_id")


def test_adjacent_rooms(hql_db):
    same(hql_db, "MATCH (a:Room)-[:ADJACENT]-(b:Room) RETURN a.label, b.label",
         "SELECT a.label, b.label FROM edges e JOIN rooms a ON a.room_id IN (e.src, e.dst) "
         "JOIN rooms b ON b.room_id IN (e.src, e.dst) AND b.room_id <> a.room_id "
         "WHERE e.kind = 'adjacent'")


# -- several patterns, WHERE ---------------------------------------------------------------------
def test_comma_patterns_and_distance(hql_db):
    same(hql_db, "MATCH (o:Object), (n:NavNode {id: 30}) WHERE distance(o, n) < 2.5 "
                 "RETURN o.id, distance(o, n) AS d",
         "SELECT o.object_id, sqrt(pow(o.centroid[1] - n.x, 2) + pow(o.centroid[2] - n.y, 2) "
         "+ pow(o.centroid[3] - n.z, 2)) AS d FROM objects o, navnodes n WHERE n.navnode_id = 30 "
         "AND d < 2.5")
    same(hql_db, "MATCH (o:Object) WHERE distance(o, [1.0, 2.5, 0.9]) < 1 RETURN o.id",
         "SELECT object_id FROM objects WHERE list_distance(centroid, [1.0, 2.5, 0.9]) < 1")


@pytest.mark.parametrize("cond, sql", [
    ("o.n_points >= 80 AND o.n_points < 500", "n_points >= 80 AND n_points < 500"),
    ("o.label = 'bed' OR NOT o.movable", "label = 'bed' OR NOT movable"),
    ("o.label IN ['bed', 'table', 'nothing']", "label IN ('bed', 'table', 'nothing')"),
    ("o.movability_score IS NULL", "movability_score IS NULL"),
    ("o.interaction_cost IS NOT NULL", "interaction_cost IS NOT NULL"),
    ("o.label STARTS WITH 'ch'", "label LIKE 'ch%'"),
    ("o.label ENDS WITH 'ox'", "label LIKE '%ox'"),
    ("o.label CONTAINS 'rig'", "label LIKE '%rig%'"),
    ("o.n_points * 2 - 10 > 100 + o.id % 7", "n_points * 2 - 10 > 100 + object_id % 7"),
    ("o.centroid[0] > 4.0", "centroid[1] > 4.0"),
    ("size(o.label) = 5", "length(label) = 5"),
    ("1 < o.id < 50", "1 < object_id AND object_id < 50"),
])
def test_where_operators(hql_db, cond, sql):
    same(hql_db, f"MATCH (o:Object) WHERE {cond} RETURN o.id",
         f"SELECT object_id FROM objects WHERE {sql}")


def test_optional_match_keeps_unmatched_rows(hql_db):
    same(hql_db, "MATCH (r:Room) OPTIONAL MATCH (r)-[:CONTAINS]->(o:Object {label: 'bed'}) "
                 "RETURN r.label, o.id",
         "SELECT r.label, o.object_id FROM rooms r LEFT JOIN objects o ON o.room_id = r.room_id "
         "AND o.label = 'bed'")
    same(hql_db, "MATCH (n:NavNode) OPTIONAL MATCH (n)-[:PASSES]->(o:Object) "
                 "RETURN n.id, o.label",
         "SELECT n.navnode_id, o.label FROM navnodes n LEFT JOIN objects o "
         "ON o.object_id = n.object_id")


# -- RETURN, aggregates, ordering, paging, WITH ------------------------------------------------
def test_aggregates(hql_db):
    same(hql_db, "MATCH (o:Object) RETURN o.room_id AS room, count(*) AS n, "
                 "count(DISTINCT o.label) AS kinds, avg(o.n_points) AS mean, "
                 "min(o.n_points) AS lo, max(o.n_points) AS hi, sum(o.n_points) AS total",
         "SELECT room_id, count(*), count(DISTINCT label), avg(n_points), min(n_points), "
         "max(n_points), sum(n_points) FROM objects GROUP BY room_id")


def test_collect_gathers_values(hql_db):
    got = rows(hql_db.query("MATCH (r:Room)-[:CONTAINS]->(o:Object {movable: false}) "
                            "WHERE o.id < 100 RETURN r.label, collect(o.label) AS labels "
                            "ORDER BY r.label"))
    assert [(r, sorted(ls)) for r, ls in got] == [("bedroom", ["bed"]),
                                                  ("kitchen", ["refrigerator", "table"])]


def test_distinct_order_skip_limit(hql_db):
    same(hql_db, "MATCH (o:Object) RETURN DISTINCT o.label ORDER BY o.label DESC",
         "SELECT DISTINCT label FROM objects ORDER BY label DESC", ordered=True)
    same(hql_db, "MATCH (o:Object) RETURN o.id AS id, o.label ORDER BY o.n_points DESC, id "
                 "SKIP 3 LIMIT 5",
         "SELECT object_id, label FROM objects ORDER BY n_points DESC, object_id "
         "LIMIT 5 OFFSET 3", ordered=True)


def test_return_node_is_a_struct_of_its_properties(hql_db):
    (row,) = rows(hql_db.query("MATCH (n:NavNode {id: 50}) RETURN n"))
    assert row[0]["id"] == 50 and row[0]["kind"] == "interactive" and row[0]["object_id"] == 23
    assert set(row[0]) == {"id", "x", "y", "z", "floor_id", "kind", "room_id", "object_id",
                           "clearance"}


def test_with_chains_and_filters(hql_db):
    same(hql_db, "MATCH (r:Room)-[:CONTAINS]->(o:Object) WITH r, count(o) AS n WHERE n > 10 "
                 "MATCH (r)-[:ADJACENT]-(other:Room) RETURN r.label, n, other.label",
         "WITH c AS (SELECT room_id, count(*) n FROM objects GROUP BY room_id HAVING n > 10) "
         "SELECT r.label, c.n, o.label FROM c JOIN rooms r USING (room_id) "
         "JOIN edges e ON e.kind = 'adjacent' AND r.room_id IN (e.src, e.dst) "
         "JOIN rooms o ON o.room_id IN (e.src, e.dst) AND o.room_id <> r.room_id")
    same(hql_db, "MATCH (o:Object) WITH o ORDER BY o.n_points DESC LIMIT 2 "
                 "MATCH (o)-[:IN]->(r:Room) RETURN o.label, r.label",
         "SELECT o.label, r.label FROM (SELECT * FROM objects ORDER BY n_points DESC LIMIT 2) o "
         "JOIN rooms r USING (room_id)")


def test_case_and_functions(hql_db):
    same(hql_db, "MATCH (o:Object) WHERE o.id < 30 RETURN toUpper(o.label), "
                 "CASE WHEN o.movable THEN 'moves' ELSE 'stays' END, round(o.n_points / 3.0), "
                 "coalesce(o.interaction_cost, -1.0), id(o)",
         "SELECT upper(label), CASE WHEN movable THEN 'moves' ELSE 'stays' END, "
         "round(n_points / 3.0), coalesce(interaction_cost, -1.0), object_id FROM objects "
         "WHERE object_id < 30")


def test_return_without_match(hql_db):
    q = r"""RETURN 1 + 2 AS three, 'it\'s' + "!" AS s, [1, 2][-1] AS i, [1, 2][0] AS j"""
    assert rows(hql_db.query(q)) == [(3, "it's!", 2, 1)]


# -- parameters, scenes, EXPLAIN -----------------------------------------------------------------
def test_parameters_are_bound(hql_db):
    same(hql_db, "MATCH (o:Object) WHERE o.label = $label AND o.n_points > $n RETURN o.id "
                 "LIMIT $k", "SELECT object_id FROM objects WHERE label = ? AND n_points > ? "
                 "LIMIT 3", params={"label": "box", "n": 10, "k": 3},
         sql_params=["box", 10])
    same(hql_db, "MATCH (o:Object) WHERE o.id IN $ids RETURN o.label",
         "SELECT label FROM objects WHERE object_id IN (20, 22)", params={"ids": [20, 22]})


def test_use_scene_version(hql_db):
    same(hql_db, "USE SCENE house VERSION 1 MATCH (o:Object) RETURN o.id",
         "SELECT object_id FROM store.objects WHERE version = 1")
    same(hql_db, "USE SCENE 'house' MATCH (o:Object) RETURN count(*)",
         "SELECT count(*) FROM objects")
    same(hql_db, "USE SCENE $s VERSION $v MATCH (o:Object) RETURN count(*)",
         "SELECT count(*) FROM store.objects WHERE version = 1", params={"s": "house", "v": 1})


def test_explain_returns_the_sql_that_gives_the_rows(hql_db):
    q = "MATCH (r:Room)-[:CONTAINS]->(o:Object) WHERE o.label = $l RETURN r.label, o.id"
    (sql,) = hql_db.query("EXPLAIN " + q, {"l": "box"})["sql"].to_pylist()
    assert "'box'" not in sql and "$scene" in sql
    import herodb.query as hq
    compiled = hq.compile_text(q, {"l": "box"})
    params = dict(compiled.params, scene=1, version=2)
    cur = hql_db.cursor()
    direct = cur.execute(sql, params).fetchall()
    assert sorted(direct) == sorted(rows(hql_db.query(q, {"l": "box"})))


# -- similarity --------------------------------------------------------------------------------
def test_similarity_to_a_vector_matches_cosine(hql_db, vectors):
    q = np.array([0.0, 0.0, 0.0, 1.0])
    got = rows(hql_db.query("MATCH (o:Object) RETURN o.id, similarity(o, [0, 0, 0, 1]) AS s "
                            "ORDER BY s DESC LIMIT 5"))
    objects = set(hql_db.sql("SELECT object_id FROM objects")["object_id"].to_pylist())
    want = sorted(((i, float(v @ q)) for i, v in vectors.items() if i in objects),
                  key=lambda x: -x[1])[:5]
    assert [g[0] for g in got] == [w[0] for w in want]
    assert all(math.isclose(g[1], w[1], abs_tol=1e-5) for g, w in zip(got, want))
    assert got[0][0] == 23                              # the carton is the box-iest object


def test_similarity_to_text_top_k_in_a_room(hql_db, vectors):
    hql = ("MATCH (r:Room {label: 'kitchen'})-[:CONTAINS]->(o:Object) "
           "WHERE similarity(o, 'kitchen furniture') > 0.5 "
           "RETURN o.id, similarity(o, 'kitchen furniture') AS s ORDER BY s DESC LIMIT 3")
    got = rows(hql_db.query(hql))
    q = ToyAxes().embed_text(["kitchen furniture"])[0]
    kitchen = hql_db.sql("SELECT object_id FROM objects WHERE room_id = 10")["object_id"]
    scored = sorted(((i, float(vectors[i] @ q)) for i in kitchen.to_pylist()),
                    key=lambda x: -x[1])
    want = [x for x in scored if x[1] > 0.5][:3]
    assert [g[0] for g in got] == [w[0] for w in want] and got[0][0] == 20
    assert all(math.isclose(g[1], w[1], abs_tol=1e-5) for g, w in zip(got, want))


def test_similarity_after_with(hql_db):
    got = rows(hql_db.query("MATCH (r:Room) WITH r ORDER BY r.area DESC "
                            "RETURN r.label, similarity(r, 'a place to sleep in a bedroom') AS s "
                            "ORDER BY s DESC"))
    assert got[0][0] == "bedroom" and got[0][1] > got[1][1]


def test_similarity_of_nodes_without_vectors_is_null(hql_db):
    got = rows(hql_db.query("MATCH (n:NavNode {id: 30}) RETURN similarity(n, 'kitchen')"))
    assert got == [(None,)]


def test_leading_optional_match_gives_one_null_row(hql_db):
    assert rows(hql_db.query("OPTIONAL MATCH (o:Object {label: 'unicorn'}) RETURN o.id")) \
        == [(None,)]
    same(hql_db, "OPTIONAL MATCH (o:Object {label: 'bed'}) RETURN o.id",
         "SELECT object_id FROM objects WHERE label = 'bed'")


def test_with_distinct_then_aggregate(hql_db):
    same(hql_db, "MATCH (o:Object) WITH DISTINCT o.label AS l RETURN count(l) AS n",
         "SELECT count(DISTINCT label) FROM objects")
    same(hql_db, "MATCH (o:Object) WITH o.room_id AS room, count(*) AS n "
                 "RETURN max(n) AS most, sum(n) AS total",
         "SELECT max(n), sum(n) FROM (SELECT room_id, count(*) n FROM objects GROUP BY 1)")


def test_relationship_variables(hql_db):
    same(hql_db, "MATCH (r:Room) OPTIONAL MATCH (r)-[c:CONTAINS]->(o:Object {label: 'bed'}) "
                 "RETURN r.label, count(c) AS n",
         "SELECT r.label, count(o.object_id) FROM rooms r LEFT JOIN objects o ON "
         "o.room_id = r.room_id AND o.label = 'bed' GROUP BY r.label")
    (row,) = hql_db.query("MATCH (n:NavNode {id: 50})-[p:PASSES]->(o) RETURN p").to_pylist()
    assert row["p"] == {"type": "PASSES"}
    got = rows(hql_db.query("MATCH (a:NavNode {id: 33})-[e:NAV]-(b:NavNode {id: 50}) "
                            "WITH e RETURN e.kind, e.via_object"))
    assert got == [("interacts", 23)]
