"""Client policy: UNAVAILABLE is retried with growing pauses, nothing else is; every call
carries a deadline; results are typed."""
from __future__ import annotations

import socket
import threading
import time

import grpc
import numpy as np
import pytest

from service_env import fill
from herodb.service.server import ServerConfig, start
from herodb_client import Client, HeroDBClientError, PathResult, SearchHit
from herodb_client.pb import herodb_pb2 as pb


class _Error(grpc.RpcError):
    def __init__(self, code):
        self._code = code

    def code(self):
        return self._code

    def details(self):
        return f"fake {self._code.name}"

    def trailing_metadata(self):
        return ()


class _Stub:
    """Fails with the given codes, then answers; records each call's timeout."""

    def __init__(self, codes):
        self.codes, self.timeouts = list(codes), []

    def ListScenes(self, request, timeout, metadata):
        self.timeouts.append(timeout)
        if self.codes:
            raise _Error(self.codes.pop(0))
        return pb.ListScenesResponse()


def _client(stub, **options) -> Client:
    c = Client("127.0.0.1:1", timeout=options.pop("timeout", 30.0), **options)
    c._stub = stub
    return c


def test_unavailable_is_retried_with_backoff(monkeypatch):
    pauses = []
    monkeypatch.setattr(time, "sleep", pauses.append)
    stub = _Stub([grpc.StatusCode.UNAVAILABLE] * 3)
    assert _client(stub, backoff=0.1).list_scenes() == []
    assert len(stub.timeouts) == 4 and len(pauses) == 3
    assert all(0.05 * 2 ** i <= p <= 0.1 * 2 ** i for i, p in enumerate(pauses))
    assert all(0 < t <= 30.0 for t in stub.timeouts)                # a deadline every time


@pytest.mark.parametrize("code", [grpc.StatusCode.NOT_FOUND, grpc.StatusCode.INTERNAL,
                                  grpc.StatusCode.DEADLINE_EXCEEDED,
                                  grpc.StatusCode.RESOURCE_EXHAUSTED])
def test_other_errors_are_not_retried(code, monkeypatch):
    monkeypatch.setattr(time, "sleep", lambda s: None)
    stub = _Stub([code, code])
    with pytest.raises(HeroDBClientError) as e:
        _client(stub).list_scenes()
    assert e.value.code == code and len(stub.timeouts) == 1


def test_retries_give_up(monkeypatch):
    monkeypatch.setattr(time, "sleep", lambda s: None)
    stub = _Stub([grpc.StatusCode.UNAVAILABLE] * 10)
    with pytest.raises(HeroDBClientError) as e:
        _client(stub, retries=2).list_scenes()
    assert e.value.code == grpc.StatusCode.UNAVAILABLE and len(stub.timeouts) == 3


class _PathStub:
    """Records PlanPath requests; answers an unreachable path."""

    def __init__(self):
        self.requests = []

    def PlanPath(self, request, timeout, metadata):
        self.requests.append(request)
        return pb.PlanPathResponse(reachable=False)


def test_plan_path_request_from_any_point_form():
    """A point as a tuple, a list, an array (any float dtype, any shape of three) or numpy
    scalars gives the same request, built in place; node ids and texts stay themselves;
    anything but three values is refused before a call."""
    stub = _PathStub()
    c = _client(stub)
    forms = [(0.5, 1.5, 0.0), [0.5, 1.5, 0], np.array([0.5, 1.5, 0.0]),
             np.array([[0.5], [1.5], [0.0]], np.float32), (np.float32(0.5), np.float64(1.5), 0)]
    for form in forms:
        c.plan_path("house", form, np.int64(37), version=2)
    for req in stub.requests:
        assert (req.scene.name, req.scene.version) == ("house", 2)
        assert req.start.WhichOneof("where") == "point"
        assert (req.start.point.x, req.start.point.y, req.start.point.z) == (0.5, 1.5, 0.0)
        assert req.goal.WhichOneof("where") == "node_id" and req.goal.node_id == 37
        assert req.packed_poses and not req.options.no_heuristic
    c.plan_path(None, "the bed", 30)
    assert stub.requests[-1].start.text == "the bed" and stub.requests[-1].scene.name == ""
    for bad in [(1.0, 2.0), [1, 2, 3, 4], np.zeros(4), (1.0, "two", 3.0)]:
        with pytest.raises(ValueError):
            c.plan_path("house", bad, 37)
    assert len(stub.requests) == len(forms) + 1


def test_reaches_a_server_that_starts_late(tmp_path):
    fill(tmp_path / "db")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    servers = []
    threading.Timer(0.5, lambda: servers.append(
        start(ServerConfig(db=tmp_path / "db", port=port)))).start()
    try:
        with Client(f"127.0.0.1:{port}", retries=8, backoff=0.1, timeout=30) as c:
            assert [s.name for s in c.list_scenes()] == ["house", "words"]
    finally:
        time.sleep(0.6)
        for s in servers:
            s.stop(1.0)


def test_typed_results(client):
    hits = client.search("house", vector=np.array([0, 1, 0, 0]), k=2)
    assert all(isinstance(h, SearchHit) for h in hits) and hits[0].label == "bedroom"
    path = client.plan_path("house", 30, 37)
    assert isinstance(path, PathResult) and path.waypoints.dtype == np.float64
    assert isinstance(path.interactions[0].position, np.ndarray)


def test_robot_loop_example_reaches_the_bed(server, capsys):
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[3] / "clients" / "python" / "examples" / "robot_loop.py"
    spec = importlib.util.spec_from_file_location("robot_loop", path)
    robot_loop = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(robot_loop)
    from service_env import TOKENS
    rc = robot_loop.main(["find the bed in the bedroom", "--server", f"127.0.0.1:{server.port}",
                          "--scene", "words", "--start", "0.5,1.5,0", "--token",
                          TOKENS["read"], "--speed", "50"])
    out = capsys.readouterr().out
    assert rc == 0 and "target: bed (object 22" in out
    assert "pushing carton" in out and "success" in out
