"""herodb sql: one read-only SQL statement over the scene tables."""
from __future__ import annotations

from herodb.commands._common import add_common, emit, open_db

NAME = "sql"
HELP = "run one read-only SQL statement (SELECT/EXPLAIN) over the scene tables"


def add_arguments(parser) -> None:
    parser.add_argument("statement", help="the SQL text")
    parser.add_argument("--max-rows", type=int, default=100_000)
    parser.add_argument("--timeout", type=float, default=30.0, help="seconds")
    add_common(parser)


def run(args) -> int:
    with open_db(args) as db:
        emit(db.sql(args.statement, max_rows=args.max_rows, timeout=args.timeout), args)
    return 0
