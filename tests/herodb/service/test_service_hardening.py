"""Clear statuses instead of internals (page tokens, nested or out-of-range HQL), a server cap
on PlanPath refinement, bounded refusal logging, and read tokens that see neither server
paths nor ingest configs; a started server's heap is frozen out of garbage collections."""
from __future__ import annotations

import gc
import logging

import grpc
import pytest

import herodb
from factories import small_house
from herodb.service.server import ServerConfig, start
from herodb_client import Client, HeroDBClientError
from herodb_client.pb import herodb_pb2 as pb
from service_env import TOKENS, client_for

SECRET_PATH = "/srv/captures/site-7/scan-2026"


@pytest.fixture(scope="module")
def pathed(tmp_path_factory, token_file):
    path = tmp_path_factory.mktemp("pathed") / "db"
    with herodb.open(path) as db:
        g = small_house()
        g.source, g.params = SECRET_PATH, {"navigation": {"vlm_url": "http://vlm.internal"}}
        db.write_scene("house", g)
    s = start(ServerConfig(db=path, port=0, token_file=token_file, workers=4))
    yield s
    s.stop(grace=2.0)


def _refused(call, code=grpc.StatusCode.INVALID_ARGUMENT) -> str:
    with pytest.raises(HeroDBClientError) as e:
        call()
    assert e.value.code == code, e.value.details
    return e.value.details


def test_read_tokens_see_no_server_paths(pathed):
    with client_for(pathed, "read") as reader:
        assert [v.source for v in reader.get_scene("house").versions] == ["scan-2026"]
        assert [v.source for s in reader.list_scenes() for v in s.versions] == ["scan-2026"]
        for statement in ("SELECT source FROM scene_versions",
                          "SELECT params FROM store.scene_versions",
                          "SELECT * FROM objects WHERE label IN (SELECT source FROM "
                          "main.scene_versions)",
                          "SELECT * FROM store.jobs"):
            _refused(lambda s=statement: reader.sql(s), grpc.StatusCode.PERMISSION_DENIED)
        assert reader.sql("SELECT count(*) AS n FROM objects")["n"][0].as_py() > 0
    with client_for(pathed, "admin") as admin:
        assert [v.source for v in admin.get_scene("house").versions] == [SECRET_PATH]
        assert admin.sql("SELECT source FROM scene_versions")["source"][0].as_py() == \
            SECRET_PATH


@pytest.mark.parametrize("token", ["-5", "1e3", "abc", "\uff19", "9" * 30, " 1"])
def test_garbage_page_tokens_are_invalid_arguments(server, token):
    with client_for(server, "read") as c:
        req = pb.ListNodesRequest(scene=pb.SceneRef(name="house"), layer=pb.LAYER_OBJECT,
                                  page_token=token)
        details = _refused(lambda: c._call("ListNodes", req))
        assert "page_token" in details and "SELECT" not in details


@pytest.mark.parametrize("query", [
    "USE SCENE house MATCH (n:Room) WHERE n.area > " + "(" * 120 + "1" + ")" * 120 +
    " RETURN n.label",
    "USE SCENE house MATCH (n:Room) WHERE n.area > 99999999999999999999999 RETURN n.label",
    "USE SCENE house MATCH (n:Room) RETURN n.label LIMIT 99999999999999999999999",
    "USE SCENE house MATCH (n:Room) WHERE n.area > 1" + " + 1" * 3000 + " RETURN n.label",
])
def test_hql_internals_become_query_errors(server, query):
    with client_for(server, "read") as c:
        details = _refused(lambda: c.query(query))
        assert "internal" not in details.lower() and "Recursion" not in details


def test_refine_time_is_capped_by_the_server(server):
    with client_for(server, "read") as c:
        for refine_time in (1e9, -1.0, float("nan")):
            details = _refused(lambda t=refine_time: c.plan_path(
                "house", (0.5, 0.5, 0.0), (3.5, 2.5, 0.0), refine=True, refine_time=t,
                timeout=10))
            assert "refine_time" in details


def test_failed_auth_is_logged_boundedly(server, caplog):
    caplog.set_level(logging.WARNING, logger="herodb.service.auth")
    with Client(f"127.0.0.1:{server.port}", token="wrong-token") as c:
        for _ in range(60):
            with pytest.raises(HeroDBClientError):
                c.list_scenes()
    refusals = [r for r in caplog.records if "refused" in r.getMessage()]
    assert 1 <= len(refusals) <= 10


def test_wire_values_become_plain_python():
    """Struct/Value/ListValue parameters read as MessageToDict would, whole numbers as ints."""
    from google.protobuf import struct_pb2
    from herodb.service.servicer import _plain
    s = struct_pb2.Struct()
    s.update({"id": 12.0, "ratio": 0.5, "big": 2.0**60, "name": "bed", "flag": True,
              "none": None, "ids": [1.0, 2.5, "x", [3.0]], "nested": {"k": 4.0, "l": []}})
    assert _plain(s) == {"id": 12, "ratio": 0.5, "big": 2.0**60, "name": "bed", "flag": True,
                         "none": None, "ids": [1, 2.5, "x", [3]],
                         "nested": {"k": 4, "l": []}}
    assert isinstance(_plain(s)["id"], int)


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_non_finite_parameters_are_invalid_arguments(server, value):
    with client_for(server, "read") as c:
        req = pb.QueryRequest(text="USE SCENE house MATCH (o:Object) WHERE o.id = $id "
                              "RETURN o.id")
        req.params.update({"id": value})
        with pytest.raises(grpc.RpcError) as e:
            c._stub.Query(req, metadata=c._metadata, timeout=30)
        assert e.value.code() == grpc.StatusCode.INVALID_ARGUMENT
        assert "finite" in e.value.details()


def test_the_heap_start_up_built_is_frozen(pathed):
    """gc.freeze after start-up: a full collection walks only what calls allocated since, not
    the modules and models loaded at start (hundreds of ms holding the GIL)."""
    assert gc.get_freeze_count() > 0
    with client_for(pathed) as c:
        assert [s.name for s in c.list_scenes()] == ["house"]
