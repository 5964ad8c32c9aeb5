"""herodb sql: one read-only SQL statement over the scene tables."""
from __future__ import annotations

from herodb.commands._common import (add_backend_arguments, add_limit_arguments, emit,
                                     open_backend)

NAME = "sql"
HELP = "run one read-only SQL statement (SELECT/EXPLAIN) over the scene tables"


def add_arguments(parser) -> None:
    parser.add_argument("statement", help="the SQL text")
    add_limit_arguments(parser)
    add_backend_arguments(parser)


def run(args) -> int:
    backend = open_backend(args)
    try:
        emit(backend.sql(args.statement, max_rows=args.max_rows, timeout=args.timeout), args)
    finally:
        backend.close()
    return 0
