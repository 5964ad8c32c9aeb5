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
    ("SELECT * FROM query('DROP TABLE store.objects')", PermissionDenied),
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


@pytest.mark.parametrize("statement", [
    "SELECT octet_length(content) AS n FROM read_blob('{db}/herodb.duckdb')",
    "SELECT content FROM read_text('{db}/herodb.duckdb')",
    "SELECT * FROM \"read_blob\"('{db}/herodb.duckdb')",
    "SELECT count(*) FROM '{db}/herodb.duckdb'",
    "SELECT count(*) FROM read_duckdb('{db}/herodb.duckdb')",
    "SELECT * FROM glob('{db}/*')",
    "WITH x AS (SELECT 1) SELECT (SELECT count(*) FROM read_blob('{db}/herodb.duckdb')) FROM x",
    "SELECT * FROM objects WHERE label IN (SELECT content FROM read_text('{db}/herodb.duckdb'))",
    "EXPLAIN SELECT * FROM read_blob('{db}/herodb.duckdb')",
    "SELECT len(list_sort(range(30000000))) AS n",
    "SELECT length(repeat('x', 1000000000)) AS n",
])
def test_own_database_file_and_unbounded_values_are_refused(db, statement):
    with pytest.raises(PermissionDenied):
        db.sql(statement.format(db=db.path))
    _unchanged(db)


@pytest.mark.parametrize("statement", [
    "EXPLAIN ANALYZE CREATE TEMP TABLE t AS SELECT 1",
    "EXPLAIN ANALYZE SELECT 1",
    "explain /* c */ analyse VACUUM",
    "EXPLAIN COMMIT",
    "EXPLAIN CREATE TEMP TABLE t AS SELECT 1",
])
def test_explain_analyze_and_explain_of_writes_are_refused(db, statement):
    with pytest.raises((PermissionDenied, QueryError)):
        db.sql(statement)
    _unchanged(db)


def test_time_limit_stops_a_long_aggregate_promptly(db):
    import time
    start = time.monotonic()
    with pytest.raises(DeadlineExceeded):
        db.sql("SELECT len(list_sort(list(range))) AS n FROM range(300000000)", timeout=0.2)
    assert time.monotonic() - start < 10   # not the minutes the whole aggregate takes
    assert db.sql("SELECT count(*) AS n FROM range(10)")["n"][0].as_py() == 10


def test_table_functions_that_generate_rows_still_work(db):
    assert db.sql("SELECT count(*) AS n FROM range(1000)")["n"][0].as_py() == 1000
    assert db.sql("SELECT sum(x) AS s FROM unnest([1, 2, 3]) t(x)")["s"][0].as_py() == 6


class _Recording:
    """A cursor that records the text of each `execute`."""

    def __init__(self, cur) -> None:
        self.cur, self.executed = cur, []

    def execute(self, text, *args):
        self.executed.append(text)
        return self.cur.execute(text, *args)

    def sql(self, *args, **kwargs):
        return self.cur.sql(*args, **kwargs)


def test_a_kept_cursor_sets_only_the_limits_that_changed(db):
    from herodb.sql import run_read_only
    cur = _Recording(db.cursor())
    for timeout in (30, 30, 5):
        run_read_only(cur, "SELECT 1 AS x", max_rows=10, timeout=timeout)
    prologues = cur.executed[::2]
    assert prologues == ["SET max_execution_time = 30000; SET operator_memory_limit = '512MB'; "
                         "BEGIN TRANSACTION READ ONLY", "BEGIN TRANSACTION READ ONLY",
                         "SET max_execution_time = 5000; BEGIN TRANSACTION READ ONLY"]
    assert cur.executed[1::2] == ["ROLLBACK"] * 3


def test_each_call_runs_under_its_own_limits_on_the_kept_cursor(db):
    def limit() -> str:
        return db.sql("SELECT current_setting('max_execution_time') AS v")["v"][0].as_py()

    with pytest.raises(DeadlineExceeded):
        db.sql("SELECT count(*) FROM range(100000000000) a", timeout=0.3)
    assert str(limit()) == "30000"      # the default again, not the last call's 0.3 s
    assert db._sql_cursor() is db._sql_cursor()
    _unchanged(db)
