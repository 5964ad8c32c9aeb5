"""Small CLI habits checked in process: progress without a terminal, the --help list of source
formats, the shell's SQL/HQL split."""
from __future__ import annotations

import io

from herodb.commands.ingest import SOURCE_FORMATS, ProgressBars
from herodb.commands.shell import is_sql


def test_progress_is_one_line_per_stage_without_a_terminal():
    log = io.StringIO()
    bars = ProgressBars(True, stream=log)
    for stage in ("fusion", "rooms"):
        for done in range(0, 101, 10):
            bars(stage, done, 100, f"{done} frames")
    bars.close()
    lines = log.getvalue().splitlines()
    assert len(lines) == 2 and "\r" not in log.getvalue()
    assert lines[0].split()[:2] == ["fusion:", "100/100"] and lines[1].startswith("     rooms")


def test_progress_off():
    log = io.StringIO()
    ProgressBars(False, stream=log)("fusion", 1, 1, "")
    assert log.getvalue() == ""


def test_help_lists_every_source_format():
    from ingest.sources import formats
    assert sorted(SOURCE_FORMATS) == sorted(formats())


def test_shell_tells_sql_from_hql():
    assert is_sql("select 1") and is_sql("EXPLAIN SELECT 1") and is_sql(
        "WITH a AS (SELECT 1) SELECT * FROM a")
    assert not is_sql("USE SCENE h MATCH (n) RETURN n") and not is_sql("EXPLAIN MATCH (n) "
                                                                         "RETURN n")
    assert not is_sql("WITH 1 AS x RETURN x")          # HQL's WITH
