"""Read-only SQL for users.

Three independent walls: the engine itself has no file or network access (set when the
database is opened, locked), DuckDB's own parser must classify the text as one SELECT or
EXPLAIN statement, and the statement runs inside a READ ONLY transaction that is rolled
back. A row limit and a time limit (an interrupt from a timer) bound the work."""
from __future__ import annotations

import threading

import duckdb
import pyarrow as pa

from herodb.errors import (DeadlineExceeded, PermissionDenied, QueryError, ResourceExhausted)

DEFAULT_MAX_ROWS = 100_000
DEFAULT_TIMEOUT = 30.0
_ALLOWED = {duckdb.StatementType.SELECT, duckdb.StatementType.EXPLAIN}


def check_read_only(text: str) -> str:
    """Return the single statement in `text` if it only reads; refuse anything else."""
    try:
        statements = duckdb.extract_statements(text)
    except duckdb.Error as exc:
        raise QueryError(_message(exc)) from None
    if len(statements) != 1:
        raise QueryError(f"expected exactly one SQL statement, got {len(statements)}")
    st = statements[0]
    if st.type not in _ALLOWED:
        raise PermissionDenied(f"only SELECT and EXPLAIN are allowed; this is a "
                               f"{st.type.name} statement")
    return st.query


def run_read_only(cur: duckdb.DuckDBPyConnection, text: str, *, max_rows: int, timeout: float,
                  params: list | None = None) -> pa.Table:
    statement = check_read_only(text)
    timer = threading.Timer(timeout, cur.interrupt)
    cur.execute("BEGIN TRANSACTION READ ONLY")
    timer.start()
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
    except duckdb.PermissionException as exc:
        raise PermissionDenied(_message(exc)) from None
    except duckdb.TransactionException as exc:  # a write inside the READ ONLY transaction
        raise PermissionDenied(_message(exc)) from None
    except duckdb.Error as exc:
        raise QueryError(_message(exc)) from None
    finally:
        timer.cancel()
        try:
            cur.execute("ROLLBACK")
        except duckdb.Error:
            pass  # the transaction was already aborted by the error


def _message(exc: Exception) -> str:
    return str(exc).strip()
