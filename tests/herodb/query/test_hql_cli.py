"""`herodb query` over an embedded database."""
from __future__ import annotations

import json

import pytest

import herodb
from factories import small_house
from herodb.cli import main


@pytest.fixture(scope="module")
def dbdir(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "db"
    with herodb.open(path) as db:
        db.write_scene("house", small_house())
    return str(path)


def test_query_json(dbdir, capsys):
    assert main(["query", "--db", dbdir, "MATCH (r:Room)-[:CONTAINS]->(o:Object) "
                 "WHERE o.n_points > $n RETURN r.label AS room, o.label ORDER BY o.label",
                 "--param", "n=100", "--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out) == [
        {"room": "bedroom", "o.label": "bed"}, {"room": "kitchen", "o.label": "refrigerator"},
        {"room": "kitchen", "o.label": "table"}]


def test_query_params_are_json_or_text_and_csv(dbdir, capsys):
    assert main(["query", "--db", dbdir, "MATCH (o:Object) WHERE o.label IN $labels AND "
                 "o.label <> $not RETURN o.id, o.label ORDER BY o.id", "--param",
                 'labels=["bed", "carton"]', "--param", "not=carton", "--format", "csv"]) == 0
    assert capsys.readouterr().out.splitlines() == ["o.id,o.label", "22,bed"]


def test_query_vector_similarity_table(dbdir, capsys):
    assert main(["query", "--db", dbdir, "MATCH (o:Object) RETURN o.label, "
                 "similarity(o, $v) AS s ORDER BY s DESC LIMIT 1", "--param", "v=[0,0,0,1]"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split() == ["o.label", "s"] and out[2].split()[0] == "carton"


def test_query_error_exits_2_with_the_caret(dbdir, capsys):
    assert main(["query", "--db", dbdir, "MATCH (r:Rom) RETURN r"]) == 2
    err = capsys.readouterr().err
    assert "QueryError" in err and "did you mean Room?" in err and "^" in err


def test_bad_param_syntax_is_an_argparse_error(dbdir, capsys):
    with pytest.raises(SystemExit):
        main(["query", "--db", dbdir, "RETURN 1", "--param", "novalue"])


def test_explain_prints_the_whole_statement(dbdir, capsys):
    assert main(["query", "--db", dbdir, "EXPLAIN MATCH (a:NavNode {id: 30})-[:NAV*1..3]-(b) "
                 "RETURN b.id"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("WITH RECURSIVE") and "$scene" in out and "..." not in out
