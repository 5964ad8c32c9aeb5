"""The CLI's search, ground, path, query and sql commands print the same thing embedded
(--db DIR) and remote (--server HOST:PORT), in every format, errors included."""
from __future__ import annotations

import json

import pytest

from service_env import TOKENS
from herodb.cli import main

COMMANDS = [
    ["search", "kitchen", "--scene", "house", "--mode", "text"],
    ["search", "--vector", "1,0,0,0", "--scene", "house", "-k", "3", "--layer", "object"],
    ["ground", "find the table in the kitchen", "--scene", "words"],
    ["path", "--scene", "house", "--from", "0.5,1.5,0", "--to", "7.5,1.5,0"],
    ["path", "--scene", "house", "--from", "30", "--to", "37", "--static"],
    ["path", "--scene", "house", "--from", "30", "--to", "37", "--refine", "--refine-seed", "4"],
    ["query", "USE SCENE house MATCH (r:Room) RETURN r.label AS label ORDER BY label"],
    ["sql", "SELECT label, movable FROM objects WHERE scene_id = 1 ORDER BY object_id"],
]


def _run(capsys, argv: list[str]) -> tuple[int, str, str]:
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.mark.parametrize("argv", COMMANDS, ids=lambda a: " ".join(a[:2]))
@pytest.mark.parametrize("fmt", ["json", "table", "csv"])
def test_same_output_embedded_and_remote(argv, fmt, db_path, server, capsys, tmp_path):
    token_file = tmp_path / "token"
    token_file.write_text(TOKENS["read"] + "\n")
    local = _run(capsys, [*argv, "--db", str(db_path), "--format", fmt])
    remote = _run(capsys, [*argv, "--server", f"127.0.0.1:{server.port}", "--token-file",
                           str(token_file), "--format", fmt])
    assert local[0] == 0 and local[1].strip()
    assert remote == local


def test_path_json_names(db_path, capsys):
    rc, out, _ = _run(capsys, ["path", "--db", str(db_path), "--scene", "house", "--from",
                               "0.5,1.5,0", "--to", "7.5,1.5,0", "--format", "json"])
    body = json.loads(out)
    assert rc == 0 and body["reachable"] is True
    assert {"reachable", "length", "cost", "waypoints", "node_ids", "interactions"} <= set(body)
    assert body["interactions"][0]["object_id"] == 23 and len(body["waypoints"][0]) == 3


@pytest.mark.parametrize("argv", [
    ["sql", "DROP TABLE objects"],
    ["sql", "SELEC 1"],
    ["query", "USE SCENE house MATCH (o:Objekt) RETURN o"],
    ["search", "x", "--scene", "nowhere", "--mode", "text"],
], ids=["write", "syntax", "hql", "missing"])
def test_same_errors_embedded_and_remote(argv, db_path, server, capsys):
    local = _run(capsys, [*argv, "--db", str(db_path)])
    remote = _run(capsys, [*argv, "--server", f"127.0.0.1:{server.port}", "--token",
                           TOKENS["read"]])
    assert local[0] == 2 and local[2].startswith(f"herodb {argv[0]}: ")
    assert remote == local
