"""Arguments and helpers shared by the subcommands."""
from __future__ import annotations

import argparse
import os
from pathlib import Path

import herodb
from herodb.errors import InvalidArgument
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


def add_limit_arguments(parser: argparse.ArgumentParser) -> None:
    """--max-rows and --timeout of the query commands, with the store's defaults."""
    from herodb.sql import DEFAULT_MAX_ROWS, DEFAULT_TIMEOUT

    parser.add_argument("--max-rows", type=int, default=DEFAULT_MAX_ROWS)
    parser.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, help="seconds")


def add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    """--db DIR (embedded) or --server HOST:PORT (remote), plus --format."""
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--db", metavar="DIR", help="database directory (embedded)")
    where.add_argument("--server", metavar="HOST:PORT", help="HeroDB server (remote)")
    remote = parser.add_argument_group("remote options (with --server)")
    tokens = remote.add_mutually_exclusive_group()
    tokens.add_argument("--token", help="bearer token (prefer --token-file or HERODB_TOKEN)")
    tokens.add_argument("--token-file", metavar="F", help="file whose first line is the token")
    remote.add_argument("--tls-ca", metavar="CA", help="CA certificate that signed the server's "
                        "(turns TLS on)")
    remote.add_argument("--tls-cert", metavar="C", help="client certificate (mTLS)")
    remote.add_argument("--tls-key", metavar="K", help="client key (mTLS)")
    remote.add_argument("--deadline", type=float, default=60.0, metavar="S",
                        help="seconds allowed for the call")
    add_format_argument(parser)


def open_backend(args: argparse.Namespace):
    """The embedded or remote backend the arguments name (see herodb.commands._backend)."""
    from herodb.commands._backend import EmbeddedBackend, RemoteBackend
    if args.db is not None:
        return EmbeddedBackend(args.db)
    token = args.token or os.environ.get("HERODB_TOKEN")
    if args.token_file:
        lines = Path(args.token_file).read_text().split()
        token = lines[0] if lines else None
    return RemoteBackend(args.server, token=token, root_certificates=args.tls_ca,
                         client_cert=args.tls_cert, client_key=args.tls_key,
                         timeout=args.deadline)


def parse_point(text: str, field: str) -> tuple[float, float, float] | int | str:
    """`X,Y,Z` -> a point, an integer -> a node id, anything else -> a text to ground."""
    parts = text.split(",")
    try:
        if len(parts) == 3:
            return tuple(float(p) for p in parts)  # type: ignore[return-value]
        if len(parts) == 1 and parts[0].strip().lstrip("-").isdigit():
            return int(parts[0])
    except ValueError:
        raise InvalidArgument(f"expected X,Y,Z numbers, got {text!r}", field=field) from None
    return text
