"""herodb sql: one read-only SQL statement over the scene tables."""
from __future__ import annotations

from herodb.commands._common import (add_backend_arguments, add_limit_arguments, emit,
                                     open_connection, read_statement)

NAME = "sql"
HELP = "run one read-only SQL statement (SELECT/EXPLAIN) over the scene tables"


def add_arguments(parser) -> None:
    parser.add_argument("statement", nargs="?", help="the SQL text (or -f FILE, or standard "
                        "input)")
    parser.add_argument("-f", "--file", metavar="FILE", help="read the statement from FILE "
                        "('-': standard input)")
    add_limit_arguments(parser)
    add_backend_arguments(parser)


def run(args) -> int:
    statement = read_statement(args, "statement")
    with open_connection(args) as conn:
        emit(conn.sql(statement, max_rows=args.max_rows, timeout=args.timeout), args)
    return 0
