"""Arguments and helpers shared by the subcommands."""
from __future__ import annotations

import argparse

import herodb
from herodb.output import add_format_argument, render


def add_db_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--db", required=True, metavar="DIR", help="database directory")


def add_common(parser: argparse.ArgumentParser) -> None:
    add_db_argument(parser)
    add_format_argument(parser)


def open_db(args: argparse.Namespace) -> herodb.Database:
    return herodb.open(args.db)


def emit(result, args: argparse.Namespace) -> None:
    print(render(result, args.format))
