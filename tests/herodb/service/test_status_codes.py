"""Errors reach the client as the right status with a readable message; a deadline stops the
work inside the server, not only the client's wait."""
from __future__ import annotations

import logging
import time

import grpc
import pytest

from service_env import client_for
from herodb.service.server import ServerConfig, start
from herodb_client import HeroDBClientError


def _code(fn, *args, **kwargs) -> HeroDBClientError:
    with pytest.raises(HeroDBClientError) as e:
        fn(*args, **kwargs)
    return e.value


def test_not_found(client):
    e = _code(client.get_scene, "nowhere")
    assert e.code == grpc.StatusCode.NOT_FOUND and "nowhere" in e.details
    assert _code(client.get_node, "house", 999).code == grpc.StatusCode.NOT_FOUND
    assert _code(client.get_scene, "house", 7).code == grpc.StatusCode.NOT_FOUND
    assert _code(client.get_job, "no-such-job").code == grpc.StatusCode.NOT_FOUND
    assert _code(client.plan_path, "house", 999, 30).code == grpc.StatusCode.NOT_FOUND


def test_bad_query_has_position(client):
    e = _code(client.query, "USE SCENE house\nMATCH (o:Objekt) RETURN o")
    assert e.code == grpc.StatusCode.INVALID_ARGUMENT and e.error_type == "QueryError"
    assert (e.line, e.column) == (2, 7) and "Objekt" in e.details and "^" in e.details
    e = _code(client.sql, "SELECT * FROM nowhere_table")
    assert e.code == grpc.StatusCode.INVALID_ARGUMENT and "nowhere_table" in e.details


def test_invalid_arguments(client):
    e = _code(client.search, "house", "x", mode="text", k=20_000)
    assert e.code == grpc.StatusCode.INVALID_ARGUMENT and "'k'" in e.details
    e = _code(client.search, "house", vector=[1, 0, 0])
    assert e.code == grpc.StatusCode.INVALID_ARGUMENT and "4" in e.details
    e = _code(client.plan_path, "house", (float("nan"), 0, 0), 30)
    assert e.code == grpc.StatusCode.INVALID_ARGUMENT and "'start'" in e.details
    assert _code(client.list_nodes, "house", "frame").code == grpc.StatusCode.INVALID_ARGUMENT
    e = _code(client.search, None, "kitchen", mode="text")      # two scenes: which?
    assert e.code == grpc.StatusCode.INVALID_ARGUMENT and "house, words" in e.details


def test_failed_precondition(client):
    e = _code(client.search, "house", "kitchen")        # client vectors cannot embed text
    assert e.code == grpc.StatusCode.FAILED_PRECONDITION and "precomputed" in e.details


def test_permission_denied_for_writing_sql(client):
    e = _code(client.sql, "DELETE FROM store.objects")
    assert e.code == grpc.StatusCode.PERMISSION_DENIED
    assert client.sql("SELECT count(*) AS n FROM store.objects")["n"][0].as_py() == 8


def test_too_many_rows(client):
    e = _code(client.sql, "SELECT * FROM range(1000)", max_rows=10)
    assert e.code == grpc.StatusCode.RESOURCE_EXHAUSTED and "10 rows" in e.details


def test_oversize_request_and_result(tmp_path, token_file):
    from service_env import fill
    fill(tmp_path / "db")
    s = start(ServerConfig(db=tmp_path / "db", port=0, token_file=token_file,
                           max_message_bytes=64 << 10))
    try:
        with client_for(s) as c:
            e = _code(c.sql, "SELECT 1 -- " + "x" * (100 << 10))
            assert e.code == grpc.StatusCode.RESOURCE_EXHAUSTED
            e = _code(c.sql, "SELECT md5(range::VARCHAR) AS s FROM range(5000)")
            assert e.code == grpc.StatusCode.RESOURCE_EXHAUSTED
            assert "message limit" in e.details
            assert c.sql("SELECT 1 AS one")["one"].to_pylist() == [1]     # still serving
    finally:
        s.stop(1.0)


def test_deadline_expires_mid_query(client, caplog):
    slow = "SELECT sum(hash(a.range * b.range)) AS h FROM range(100000) a, range(100000) b"
    t0 = time.monotonic()
    with caplog.at_level(logging.INFO, logger="herodb.service.servicer"):
        e = _code(client.sql, slow, timeout=0.5)
        assert e.code == grpc.StatusCode.DEADLINE_EXCEEDED
        # the server interrupted the statement itself (10^10 rows would take minutes)
        while not any("Sql: DEADLINE_EXCEEDED" in r.getMessage() for r in caplog.records):
            assert time.monotonic() - t0 < 20, "the server kept running the query"
            time.sleep(0.05)
    assert client.sql("SELECT 2 AS two")["two"].to_pylist() == [2]


def test_deadline_already_spent_by_path_search(client):
    # refined, so the call's work (a floor map read, rasters, OMPL) surely outlasts the 1 ms
    # the client sends: a bare path search on this small house can now answer within 1 ms
    e = _code(client.plan_path, "house", 30, 37, refine=True, timeout=0.000001)
    assert e.code == grpc.StatusCode.DEADLINE_EXCEEDED
