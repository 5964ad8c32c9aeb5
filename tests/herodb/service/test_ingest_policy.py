"""A client picks among what the operator configured: it never names the URL, environment
variable or file path the server follows, and reads server-side sources only under the
operator's --ingest-root."""
from __future__ import annotations

import os

import grpc
import pytest

from herodb.errors import PermissionDenied
from herodb.service.server import ServerConfig, start
from herodb.service.settings import ServiceSettings
from herodb_client import HeroDBClientError
from service_env import client_for, fill

SYNTHETIC = "synthetic:seed=1,rooms=3,width=96,height=72,stride=30"
OPERATOR = """
[ingest.navigation]
efficiency_threshold = 0.5

[verifiers.gemini]
url = "http://vlm.internal:8000/v1"
model = "gemini-2.5-pro"
api_key_env = "HERODB_GEMINI_KEY"
"""


@pytest.fixture
def operator_file(tmp_path):
    p = tmp_path / "herodb.toml"
    p.write_text(OPERATOR)
    return p


@pytest.fixture
def rooted(tmp_path, token_file, operator_file):
    root = tmp_path / "captures"
    (root / "inside").mkdir(parents=True)
    (tmp_path / "outside").mkdir()
    os.symlink(tmp_path / "outside", root / "escape")
    fill(tmp_path / "db")
    s = start(ServerConfig(db=tmp_path / "db", port=0, token_file=token_file, workers=4,
                           config=operator_file, ingest_root=root))
    yield s, root
    s.stop(grace=2.0)


def _refused(call, code=grpc.StatusCode.PERMISSION_DENIED) -> str:
    with pytest.raises(HeroDBClientError) as e:
        call()
    assert e.value.code == code, e.value.details
    return e.value.details


@pytest.mark.parametrize("config", [
    {"navigation": {"verifier": "vlm", "vlm_url": "http://attacker.example/v1",
                    "vlm_model": "m", "vlm_api_key_env": "AWS_SECRET_ACCESS_KEY"}},
    {"navigation": {"vlm_url": "http://attacker.example/v1"}},
    {"navigation": {"vlm_api_key_env": "HOME"}},
    {"navigation": {"verifier": "vlm"}},
    {"navigation": {"verifier": "http://attacker.example/v1"}},
    {"embed": {"embedder": "open_clip:ViT-B-32:/etc/passwd"}},
])
def test_client_cannot_name_urls_env_vars_or_files(fresh_server, config):
    with client_for(fresh_server, "write") as c:
        details = _refused(lambda: c.ingest_frames("x", [], config=config))
        assert "config." in details
        _refused(lambda: c.start_ingest(SYNTHETIC, "x", config=config))
    assert fresh_server.jobs.get_all() == []


def test_client_picks_an_operator_endpoint_by_name(operator_file):
    settings = ServiceSettings.load(operator_file)
    cfg = settings.ingest_config({"navigation": {"verifier": "gemini", "join_radius": 1.5}})
    nav = cfg.navigation
    assert (nav.verifier, nav.vlm_url, nav.vlm_model, nav.vlm_api_key_env) == (
        "vlm", "http://vlm.internal:8000/v1", "gemini-2.5-pro", "HERODB_GEMINI_KEY")
    assert nav.join_radius == 1.5 and nav.efficiency_threshold == 0.5   # operator default kept
    assert settings.ingest_config({"navigation": {"verifier": "none"}}).navigation.verifier \
        == "none"
    with pytest.raises(PermissionDenied, match="prior, clip, none, gemini"):
        settings.ingest_config({"navigation": {"verifier": "other"}})
    assert "HERODB_GEMINI_KEY" not in str(settings.public())


def test_no_server_paths_without_an_ingest_root(fresh_server, tmp_path):
    with client_for(fresh_server, "write") as c:
        details = _refused(lambda: c.start_ingest(str(tmp_path), "x"))
        assert "--ingest-root" in details
        _refused(lambda: c.start_ingest("/etc", "x"))
    assert fresh_server.jobs.get_all() == []


def test_paths_outside_the_root_are_refused_alike(rooted, tmp_path):
    server, root = rooted
    with client_for(server, "write") as c:
        answers = {_refused(lambda p=p: c.start_ingest(p, "x")) for p in (
            "/etc/passwd", "/no/such/place", "../outside", str(tmp_path / "outside"),
            "escape", str(root / "escape"), "inside/../../outside")}
        assert len(answers) == 1 and "outside the server's ingest root" in answers.pop()
        # inside the root: an ordinary answer about the source itself
        details = _refused(lambda: c.start_ingest("inside", "x"),
                           grpc.StatusCode.INVALID_ARGUMENT)
        assert "layout" in details
    assert server.jobs.get_all() == []


def test_bad_operator_config_stops_the_server(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[ingest.navigation]\nno_such = 1\n")
    with pytest.raises(Exception, match="no_such"):
        start(ServerConfig(db=tmp_path / "db", port=0, config=bad))
