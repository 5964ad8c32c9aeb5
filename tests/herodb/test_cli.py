"""The CLI over an embedded database, with --format json."""
from __future__ import annotations

import json

import pytest

import herodb
from factories import small_house
from herodb.cli import main


@pytest.fixture
def dbdir(tmp_path):
    with herodb.open(tmp_path / "db") as db:
        db.write_scene("house", small_house())
        db.write_scene("house", small_house(2))
    return str(tmp_path / "db")


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_scenes_json(dbdir, capsys):
    [row] = _json(capsys, ["scenes", "--db", dbdir, "--format", "json"])
    assert row["name"] == "house" and row["versions"] == [1, 2] and row["objects"] == 6


def test_sql_formats(dbdir, capsys):
    rows = _json(capsys, ["sql", "SELECT label FROM objects ORDER BY label LIMIT 2",
                          "--db", dbdir, "--format", "json"])
    assert rows == [{"label": "bed"}, {"label": "box"}]
    assert main(["sql", "SELECT 1 AS a, 'x' AS b", "--db", dbdir, "--format", "csv"]) == 0
    assert capsys.readouterr().out.splitlines() == ["a,b", "1,x"]


def test_refusal_is_one_line_and_exit_2(dbdir, capsys):
    assert main(["sql", "DROP TABLE store.objects", "--db", dbdir]) == 2
    err = capsys.readouterr().err
    assert "PermissionDenied" in err and "DROP" in err


def test_export_import_delete(dbdir, tmp_path, capsys):
    out = _json(capsys, ["export", "house", str(tmp_path / "b"), "--version", "1", "--db", dbdir,
                         "--format", "json"])
    assert out["bundle"].endswith("/b")
    out = _json(capsys, ["import", str(tmp_path / "b"), "--scene", "copy", "--db", dbdir,
                         "--format", "json"])
    assert out == {"scene": "copy", "version": 1}
    _json(capsys, ["delete", "house", "--version", "2", "--db", dbdir, "--format", "json",
                   "--yes"])
    rows = _json(capsys, ["scenes", "--db", dbdir, "--format", "json"])
    assert {r["name"]: r["versions"] for r in rows} == {"copy": [1], "house": [1]}
    _json(capsys, ["delete", "house", "--db", dbdir, "--format", "json", "--yes"])
    assert [r["name"] for r in _json(capsys, ["scenes", "--db", dbdir, "--format", "json"])] \
        == ["copy"]
