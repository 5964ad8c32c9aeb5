"""Refusals: no token, a wrong token, a role too weak, a TLS client that does not trust the
server, a client without a certificate under mTLS. Each is refused with the right status
and changes nothing."""
from __future__ import annotations

import logging

import grpc
import pytest

from tls_certs import make_ca, make_leaf
from service_env import TOKENS, client_for, fill
from herodb.errors import InvalidArgument
from herodb.service.auth import TokenStore
from herodb.service.server import ServerConfig, start
from herodb_client import Client, HeroDBClientError


def _code(fn, *args, **kwargs) -> grpc.StatusCode:
    with pytest.raises(HeroDBClientError) as e:
        fn(*args, **kwargs)
    return e.value.code


def _state(server) -> list:
    with client_for(server, "admin") as c:
        return [(s.name, s.current_version, [v.version for v in s.versions])
                for s in c.list_scenes()]


def test_no_token_and_wrong_token(server):
    with client_for(server, None) as anonymous:
        assert _code(anonymous.list_scenes) == grpc.StatusCode.UNAUTHENTICATED
        assert anonymous.health() == "SERVING"       # health stays open for probes
    with Client(f"127.0.0.1:{server.port}", token="not-a-token-of-ours") as wrong:
        assert _code(wrong.list_scenes) == grpc.StatusCode.UNAUTHENTICATED
        assert _code(wrong.search, "house", "kitchen", mode="text") == \
            grpc.StatusCode.UNAUTHENTICATED
    with Client(f"127.0.0.1:{server.port}", token=TOKENS["read"][:-1]) as prefix:
        assert _code(prefix.list_scenes) == grpc.StatusCode.UNAUTHENTICATED


def test_read_token_cannot_ingest_cancel_or_delete(fresh_server):
    before = _state(fresh_server)
    with client_for(fresh_server, "read") as reader:
        e = pytest.raises(HeroDBClientError, reader.start_ingest,
                          "synthetic:seed=1,rooms=3", "new").value
        assert e.code == grpc.StatusCode.PERMISSION_DENIED and "write" in e.details
        assert _code(reader.ingest_frames, "new", []) == grpc.StatusCode.PERMISSION_DENIED
        assert _code(reader.cancel_job, "x") == grpc.StatusCode.PERMISSION_DENIED
        assert _code(reader.delete_scene, "house") == grpc.StatusCode.PERMISSION_DENIED
        assert _code(reader.delete_scene, "house", 1) == grpc.StatusCode.PERMISSION_DENIED
        assert len(reader.list_scenes()) == 2                       # reading is allowed
    with client_for(fresh_server, "write") as writer:
        assert _code(writer.delete_scene, "house") == grpc.StatusCode.PERMISSION_DENIED
    assert _state(fresh_server) == before
    assert fresh_server.jobs.get_all() == []


def test_admin_deletes_a_version_then_the_scene(fresh_server):
    from factories import small_house
    assert fresh_server.db.write_scene("house", small_house(n_extra_objects=3)) == 2
    with client_for(fresh_server, "admin") as admin:
        info = admin.get_scene("house")
        assert info.current_version == 2 and info.counts["objects"] == 7
        old = admin.get_scene("house", 1)
        assert old.counted_version == 1 and old.counts["objects"] == 4
        r = admin.delete_scene("house", 1)
        assert not r.scene_deleted and r.remaining_versions == [2]
        assert _code(admin.get_scene, "house", 1) == grpc.StatusCode.NOT_FOUND
        assert len(admin.list_nodes("house", "object")) == 7
        r = admin.delete_scene("house")
        assert r.scene_deleted and r.remaining_versions == []
        assert [s.name for s in admin.list_scenes()] == ["words"]
        assert _code(admin.get_scene, "house") == grpc.StatusCode.NOT_FOUND


def test_tokens_never_logged(fresh_server, caplog):
    with caplog.at_level(logging.DEBUG):
        with client_for(fresh_server, "read") as reader:
            _code(reader.delete_scene, "house")
        with Client(f"127.0.0.1:{fresh_server.port}", token="wrong-secret-xyz") as wrong:
            _code(wrong.list_scenes)
    text = "\n".join(r.getMessage() for r in caplog.records)
    assert "refused" in text
    assert all(t not in text for t in [*TOKENS.values(), "wrong-secret-xyz"])


def test_token_file_errors_name_the_line_not_the_token(tmp_path):
    bad = tmp_path / "tokens"
    bad.write_text("good-token-123456 read\nsecret-token-abcdef superuser\n")
    with pytest.raises(InvalidArgument) as e:
        TokenStore.load(bad)
    assert "line 2" in str(e.value) and "secret-token" not in str(e.value)
    bad.write_text("# nothing\n")
    with pytest.raises(InvalidArgument, match="no tokens"):
        TokenStore.load(bad)


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    d = tmp_path_factory.mktemp("pki")
    ca, ca_cert, ca_key = make_ca(d, "herodb-test-ca")
    other, other_cert, other_key = make_ca(d, "someone-else-ca")
    return {"ca": ca, "other": other,
            "server": make_leaf(d, "server", ca_cert, ca_key, server=True),
            "client": make_leaf(d, "client", ca_cert, ca_key, server=False),
            "stranger": make_leaf(d, "stranger", other_cert, other_key, server=False)}


def _tls_server(tmp_path, pki, mtls: bool):
    fill(tmp_path / "db")
    return start(ServerConfig(db=tmp_path / "db", port=0, tls_cert=pki["server"].cert,
                              tls_key=pki["server"].key,
                              tls_client_ca=pki["ca"].cert if mtls else None))


def test_tls_client_must_trust_the_server(tmp_path, pki):
    s = _tls_server(tmp_path, pki, mtls=False)
    target = f"localhost:{s.port}"
    try:
        with Client(target, root_certificates=pki["ca"].cert, retries=0) as good:
            assert [x.name for x in good.list_scenes()] == ["house", "words"]
        with Client(target, root_certificates=pki["other"].cert, retries=0,
                    timeout=5) as distrustful:
            assert _code(distrustful.list_scenes) == grpc.StatusCode.UNAVAILABLE
        with Client(target, retries=0, timeout=5) as plaintext:
            assert _code(plaintext.list_scenes) == grpc.StatusCode.UNAVAILABLE
    finally:
        s.stop(1.0)


def test_mtls_requires_a_client_certificate_from_the_ca(tmp_path, pki):
    s = _tls_server(tmp_path, pki, mtls=True)
    target = f"localhost:{s.port}"
    try:
        with Client(target, root_certificates=pki["ca"].cert, client_cert=pki["client"].cert,
                    client_key=pki["client"].key, retries=0) as good:
            assert len(good.list_scenes()) == 2
        with Client(target, root_certificates=pki["ca"].cert, retries=0, timeout=5) as anon:
            assert _code(anon.list_scenes) == grpc.StatusCode.UNAVAILABLE
        with Client(target, root_certificates=pki["ca"].cert,
                    client_cert=pki["stranger"].cert, client_key=pki["stranger"].key,
                    retries=0, timeout=5) as stranger:
            assert _code(stranger.list_scenes) == grpc.StatusCode.UNAVAILABLE
    finally:
        s.stop(1.0)


def test_binds_loopback_by_default(tmp_path):
    assert ServerConfig(db=tmp_path).host == "127.0.0.1"
    fill(tmp_path / "db")
    s = start(ServerConfig(db=tmp_path / "db", port=0))
    try:
        with Client(f"127.0.0.1:{s.port}") as c:        # no token file: no authentication
            assert len(c.list_scenes()) == 2
    finally:
        s.stop(1.0)


def test_server_options_are_checked(tmp_path, pki):
    with pytest.raises(InvalidArgument, match="go together"):
        start(ServerConfig(db=tmp_path / "db", port=0, tls_cert=pki["server"].cert))
    with pytest.raises(InvalidArgument, match="need server TLS"):
        start(ServerConfig(db=tmp_path / "db", port=0, tls_client_ca=pki["ca"].cert))
    with pytest.raises(InvalidArgument, match="token file"):
        start(ServerConfig(db=tmp_path / "db", port=0, token_file=tmp_path / "missing"))
    with pytest.raises(InvalidArgument, match="TLS key"):
        start(ServerConfig(db=tmp_path / "db", port=0, tls_cert=pki["server"].cert,
                           tls_key=tmp_path / "missing.key"))


def test_a_taken_port_is_refused(server, tmp_path):
    with pytest.raises(InvalidArgument, match="cannot bind"):
        start(ServerConfig(db=tmp_path / "other", port=server.port))
