"""Read-only SQL cannot write, read files, attach, install or run away."""
from __future__ import annotations

import pytest

import herodb
from factories import small_house
from herodb.errors import DeadlineExceeded, PermissionDenied, QueryError, ResourceExhausted


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    d = herodb.open(tmp_path_factory.mktemp("sql") / "db")
    d.write_scene("house", small_house(20))
    yield d
    d.close()


def _unchanged(db):
    assert db.sql("SELECT count(*) AS n FROM objects")["n"][0].as_py() == 24
    assert db.sql("SELECT count(*) AS n FROM store.scene_versions")["n"][0].as_py() == 1


@pytest.mark.parametrize("statement, error", [
    ("SELECT * FROM read_csv('/etc/passwd')", PermissionDenied),
    ("SELECT * FROM read_text('/etc/passwd')", PermissionDenied),
    ("SELECT * FROM read_parquet('http://example.com/x.parquet')", PermissionDenied),
    ("COPY store.objects TO '/tmp/herodb-leak.csv'", PermissionDenied),
    ("ATTACH '/tmp/herodb-other.duckdb' AS other", PermissionDenied),
    ("DROP TABLE store.objects", PermissionDenied),
    ("DELETE FROM store.objects", PermissionDenied),
    ("INSERT INTO store.scenes VALUES (9, 'x', 1, 1, now(), NULL)", PermissionDenied),
    ("CREATE TABLE t AS SELECT 1", PermissionDenied),
    ("INSTALL httpfs", PermissionDenied),
    ("LOAD httpfs", PermissionDenied),
    ("SET enable_external_access = true", PermissionDenied),
    ("PRAGMA enable_profiling", PermissionDenied),
    ("SELECT 1; DROP TABLE store.objects", QueryError),
    ("SELECT * FROM query('DROP TABLE store.objects')", QueryError),
])
def test_refused_and_nothing_changed(db, statement, error, tmp_path):
    with pytest.raises(error):
        db.sql(statement)
    _unchanged(db)


def test_copy_did_not_write_a_file():
    import os
    assert not os.path.exists("/tmp/herodb-leak.csv")


def test_select_and_explain_work(db):
    t = db.sql("SELECT label, count(*) AS n FROM objects GROUP BY label ORDER BY n DESC, label")
    assert t.column_names == ["label", "n"]
    assert sum(t["n"].to_pylist()) == 24
    plan = db.sql("EXPLAIN SELECT * FROM objects")
    assert plan.num_rows >= 1


def test_parameters_are_bound(db):
    t = db.sql("SELECT label FROM objects WHERE label = ?", params=["bed' OR '1'='1"])
    assert t.num_rows == 0


def test_row_limit(db):
    with pytest.raises(ResourceExhausted, match="more than 10 rows"):
        db.sql("SELECT * FROM range(11)", max_rows=10)
    assert db.sql("SELECT * FROM range(10)", max_rows=10).num_rows == 10


def test_time_limit(db):
    with pytest.raises(DeadlineExceeded):
        db.sql("SELECT count(*) FROM range(100000000000) a", timeout=0.3)
    _unchanged(db)


def test_syntax_error_is_a_query_error(db):
    with pytest.raises(QueryError, match="syntax error"):
        db.sql("SELEC * FROM objects")
