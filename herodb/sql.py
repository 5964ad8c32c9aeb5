"""Read-only SQL for users.

Independent walls: the engine itself has no file or network access (set when the database is
opened, locked); DuckDB's own parser must classify the text as one SELECT (or EXPLAIN of one,
never EXPLAIN ANALYZE); the parsed statement may call no function that reads files or runs
other SQL (DuckDB always lets `read_blob` read its own database file) nor the scalar
generators that build one unbounded value; and it runs inside a READ ONLY transaction that is
rolled back. A row limit, a time limit (DuckDB's `max_execution_time` on the cursor: the
engine interrupts itself, no timer thread per query) and a memory cap on query intermediates
(`operator_memory_limit` on the cursor: sorts and hash tables beyond it spill) bound the
work."""
from __future__ import annotations

import functools
import json
import re
import threading
import weakref

import duckdb
import pyarrow as pa

from herodb.errors import (DeadlineExceeded, PermissionDenied, QueryError, ResourceExhausted)

DEFAULT_MAX_ROWS = 100_000
DEFAULT_TIMEOUT = 30.0
DEFAULT_MEMORY = "512MB"          # per query, for sorts, hash tables and other intermediates
# the per-cursor settings user SQL runs under (allowed to change on a locked configuration),
# in the order of `run_read_only`'s limits
CURSOR_SETTINGS = ["max_execution_time", "operator_memory_limit"]
# table functions a query may call; every other one reads files, runs SQL or changes state
TABLE_FUNCTIONS = {"range", "generate_series", "unnest"}
# scalar functions whose output size is not bounded by the data (one value DuckDB cannot
# interrupt while it is being built or sorted)
UNBOUNDED_SCALARS = {"range", "generate_series", "repeat", "list_resize", "array_resize",
                     "lpad", "rpad", "query", "query_table"}
_PLAIN_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_parser = duckdb.connect(":memory:", config={"enable_external_access": False,
                                            "lock_configuration": True})
_parser_lock = threading.Lock()
# (max_execution_time ms, operator_memory_limit) last set on each cursor: a cursor reused for
# the same limits is not SET again (each SET is a statement of its own, as costly as a small
# query)
_applied: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_applied_lock = threading.Lock()


def check_read_only(text: str, hidden: frozenset[str] = frozenset()) -> str:
    """Return the single statement in `text` if it only reads (and names none of the
    `hidden` tables); refuse anything else."""
    st = _one_statement(text)
    if st.type == duckdb.StatementType.EXPLAIN:
        inner = _explained(st.query)
        if _one_statement(inner).type != duckdb.StatementType.SELECT:
            raise PermissionDenied("EXPLAIN is allowed of a SELECT only")
        _check_calls(inner, hidden)
        return st.query
    if st.type != duckdb.StatementType.SELECT:
        raise PermissionDenied(f"only SELECT and EXPLAIN are allowed; this is a "
                               f"{st.type.name} statement")
    _check_calls(st.query, hidden)
    return st.query


def _one_statement(text: str):
    try:
        statements = duckdb.extract_statements(text)
    except duckdb.Error as exc:
        raise QueryError(_message(exc)) from None
    if len(statements) != 1:
        raise QueryError(f"expected exactly one SQL statement, got {len(statements)}")
    return statements[0]


def _explained(statement: str) -> str:
    """The statement after EXPLAIN; EXPLAIN ANALYZE (which executes it) is refused."""
    starts = [pos for pos, kind in duckdb.tokenize(statement)
              if kind != duckdb.token_type.comment]
    if len(starts) < 2:
        raise QueryError("EXPLAIN of nothing")
    rest = statement[starts[1]:]
    if re.match(r"ANALY[SZ]E\b", rest, re.IGNORECASE):
        raise PermissionDenied("EXPLAIN ANALYZE runs the statement; use EXPLAIN")
    return rest


@functools.lru_cache(maxsize=1024)
def _calls(statement: str) -> tuple[tuple[str, str], ...]:
    """(kind, name) of every function call and ("table", name) of every table the parsed
    statement names; kind is "table" for table functions, "scalar" otherwise."""
    with _parser_lock:
        tree = json.loads(_parser.execute("SELECT json_serialize_sql(?)", [statement]
                                          ).fetchall()[0][0])
    if tree.get("error"):
        raise QueryError(tree.get("error_message", "cannot parse the statement"))
    found: list[tuple[str, str]] = []

    def walk(node, table_call: bool = False) -> None:
        if isinstance(node, list):
            for item in node:
                walk(item)
        elif isinstance(node, dict):
            if node.get("type") == "TABLE_FUNCTION":
                walk(node.get("function"), table_call=True)
                walk([v for k, v in node.items() if k != "function"])
                return
            if node.get("type") == "BASE_TABLE":
                found.append(("relation", str(node.get("table_name", ""))))
            if "function_name" in node:
                found.append(("table" if table_call else "scalar",
                              str(node["function_name"]).lower()))
            for value in node.values():
                walk(value)

    walk(tree.get("statements", []))
    return tuple(found)


def _check_calls(statement: str, hidden: frozenset[str]) -> None:
    for kind, name in _calls(statement):
        if kind == "relation" and not _PLAIN_NAME.fullmatch(name):
            raise PermissionDenied(f"{name!r} is not a table of this database (files cannot "
                                   "be read from SQL)")
        if kind == "relation" and name.lower() in hidden:
            raise PermissionDenied(f"table {name} is not readable with this token's role")
        if kind == "table" and name not in TABLE_FUNCTIONS:
            raise PermissionDenied(f"table function {name}() is not allowed; allowed: "
                                   f"{', '.join(sorted(TABLE_FUNCTIONS))}")
        if kind == "scalar" and name in UNBOUNDED_SCALARS:
            raise PermissionDenied(f"function {name}() is not allowed in read-only SQL (its "
                                   "result size is unbounded); use the table function "
                                   "`FROM range(n)` and aggregate")


def run_read_only(cur: duckdb.DuckDBPyConnection, text: str, *, max_rows: int, timeout: float,
                  params: list | dict | None = None, memory: str = DEFAULT_MEMORY,
                  trusted: bool = False, hidden: frozenset[str] = frozenset()) -> pa.Table:
    """Run `text` on `cur` read-only under the limits. `trusted` statements (compiled by
    HeroDB itself, e.g. from HQL) skip the function check, never the other walls; `hidden`
    names tables the statement may not read. A limit is SET only where it differs from the
    one this function last set on `cur` (a reused cursor at the same limits: one statement
    before the query, BEGIN, instead of three)."""
    statement = text if trusted else check_read_only(text, hidden)
    limits = (max(1, int(timeout * 1000)), f"'{_memory(memory)}'")
    with _applied_lock:
        before = _applied.get(cur, (None, None))
    cur.execute("".join(f"SET {name} = {value}; " for name, value, old in
                        zip(CURSOR_SETTINGS, limits, before) if value != old)
                + "BEGIN TRANSACTION READ ONLY")
    with _applied_lock:
        _applied[cur] = limits
    try:
        reader = cur.sql(statement, params=params or None).to_arrow_reader(8192)
        batches, rows = [], 0
        for batch in reader:
            rows += batch.num_rows
            if rows > max_rows:
                reader.close()
                raise ResourceExhausted(f"the result has more than {max_rows} rows; add a "
                                        "LIMIT or aggregate")
            batches.append(batch)
        return pa.Table.from_batches(batches, schema=reader.schema)
    except duckdb.InterruptException:
        raise DeadlineExceeded(f"the statement ran longer than {timeout:g} s") from None
    except duckdb.OutOfMemoryException as exc:
        raise ResourceExhausted(f"the statement needs more memory than allowed: "
                                f"{_message(exc)}") from None
    except duckdb.PermissionException as exc:
        raise PermissionDenied(_message(exc)) from None
    except duckdb.TransactionException as exc:  # a write inside the READ ONLY transaction
        raise PermissionDenied(_message(exc)) from None
    except duckdb.Error as exc:
        raise QueryError(_message(exc)) from None
    finally:
        try:
            cur.execute("ROLLBACK")
        except duckdb.Error:
            pass  # the transaction was already aborted by the error


def _memory(value: str) -> str:
    if not re.fullmatch(r"\d+(\.\d+)?\s*[KMGT]i?B", str(value)):
        raise QueryError(f"memory limit {value!r} is not like 512MB")
    return str(value)


def _message(exc: Exception) -> str:
    return str(exc).strip()
