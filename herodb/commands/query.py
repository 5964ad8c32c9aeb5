"""herodb query: run one HQL query (docs/hql.md)."""
from __future__ import annotations

import argparse
import json

from herodb.commands._common import (add_backend_arguments, add_limit_arguments, emit,
                                     open_connection, read_statement)

NAME = "query"
HELP = "run an HQL graph query (MATCH ... RETURN ..., CALL ground/path, EXPLAIN)"


def _param(text: str) -> tuple[str, object]:
    """k=v; v is read as JSON (numbers, true, null, "text", [1, 2]) and else kept as text."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        return key.lstrip("$"), json.loads(value)
    except json.JSONDecodeError:
        return key.lstrip("$"), value


def add_arguments(parser) -> None:
    parser.add_argument("text", nargs="?", help="the HQL query (or -f FILE, or standard input)")
    parser.add_argument("-f", "--file", metavar="FILE", help="read the query from FILE ('-': "
                        "standard input)")
    parser.add_argument("--param", action="append", type=_param, default=[], metavar="K=V",
                        help="bind $K (VALUE is JSON, or else a string); repeatable")
    add_limit_arguments(parser)
    add_backend_arguments(parser)


def run(args) -> int:
    text = read_statement(args, "text")
    with open_connection(args) as conn:
        result = conn.query(text, dict(args.param), max_rows=args.max_rows,
                            timeout=args.timeout)
    if args.format == "table" and text.lstrip()[:7].upper() == "EXPLAIN" and \
            result.column_names == ["sql"]:
        print(result.column("sql")[0].as_py())      # the whole statement, not a table cell
    else:
        emit(result, args)
    return 0
