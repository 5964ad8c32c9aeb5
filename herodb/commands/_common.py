"""Arguments and helpers shared by the subcommands."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import herodb
from herodb.dbdir import require_database
from herodb.errors import InvalidArgument
from herodb.output import add_format_argument, render

DB_ENV, SERVER_ENV, TOKEN_ENV = "HERODB_DB", "HERODB_SERVER", "HERODB_TOKEN"


def add_db_argument(parser: argparse.ArgumentParser) -> None:
    """--db DIR for the commands that only work on a database directory."""
    parser.add_argument("--db", metavar="DIR", default=None,
                        help=f"database directory (default: ${DB_ENV})")


def database_path(args: argparse.Namespace) -> str:
    path = args.db or os.environ.get(DB_ENV)
    if not path:
        raise InvalidArgument(f"name the database: --db DIR (or set {DB_ENV})", field="--db")
    return path


def add_common(parser: argparse.ArgumentParser) -> None:
    add_db_argument(parser)
    add_format_argument(parser)


def open_db(args: argparse.Namespace, *, create: bool = False,
            read_only: bool = False) -> herodb.Database:
    """The embedded database of --db; only the commands that create one pass create=True."""
    path = database_path(args)
    if not create:
        require_database(path)
    return herodb.open(path, read_only=read_only)


def emit(result, args: argparse.Namespace) -> None:
    print(render(result, args.format))


def add_limit_arguments(parser: argparse.ArgumentParser) -> None:
    """--max-rows and --timeout of the query commands, with the store's defaults."""
    from herodb.sql import DEFAULT_MAX_ROWS, DEFAULT_TIMEOUT

    parser.add_argument("--max-rows", type=int, default=DEFAULT_MAX_ROWS)
    parser.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, help="seconds")


def add_backend_arguments(parser: argparse.ArgumentParser, *, output: bool = True) -> None:
    """--db DIR (embedded) or --server HOST:PORT (remote), plus --format."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--db", metavar="DIR", help=f"database directory, embedded (default: "
                       f"${DB_ENV})")
    where.add_argument("--server", metavar="HOST:PORT", help=f"HeroDB server, remote "
                       f"(default: ${SERVER_ENV})")
    remote = parser.add_argument_group("remote options (with --server)")
    tokens = remote.add_mutually_exclusive_group()
    tokens.add_argument("--token", help=f"bearer token (prefer --token-file or ${TOKEN_ENV})")
    tokens.add_argument("--token-file", metavar="F", help="file whose first line is the token")
    remote.add_argument("--tls-ca", metavar="CA", help="CA certificate that signed the server's "
                        "(turns TLS on)")
    remote.add_argument("--tls-cert", metavar="C", help="client certificate (mTLS)")
    remote.add_argument("--tls-key", metavar="K", help="client key (mTLS)")
    remote.add_argument("--deadline", type=float, default=60.0, metavar="S",
                        help="seconds allowed for the call")
    if output:
        add_format_argument(parser)


def _where(args: argparse.Namespace) -> tuple[str | None, str | None]:
    """(directory, server) from the flags, else from $HERODB_SERVER / $HERODB_DB."""
    if args.db or args.server:
        return args.db, args.server
    db, server = os.environ.get(DB_ENV), os.environ.get(SERVER_ENV)
    if db and server:
        raise InvalidArgument(f"both {DB_ENV} and {SERVER_ENV} are set: pass --db or --server",
                              field="--db")
    if not (db or server):
        raise InvalidArgument(f"name the database: --db DIR or --server HOST:PORT (or set "
                              f"{DB_ENV} / {SERVER_ENV})", field="--db")
    return db, server


def open_connection(args: argparse.Namespace, *, write: bool = False,
                    create: bool = False) -> herodb.Connection:
    """The embedded or remote connection the arguments name. Reading commands open a
    directory read-only (several may run at once) and refuse one that is not a database."""
    db, server = _where(args)
    if db is not None:
        return herodb.connect(db, read_only=not write, create=create)
    token = args.token or os.environ.get(TOKEN_ENV)
    if args.token_file:
        lines = Path(args.token_file).read_text().split()
        token = lines[0] if lines else None
    target = server if "://" in server else f"grpc://{server}"
    return herodb.connect(target, token=token, root_certificates=args.tls_ca,
                          client_cert=args.tls_cert, client_key=args.tls_key,
                          timeout=args.deadline)


def read_statement(args: argparse.Namespace, name: str) -> str:
    """The statement from the positional argument, `-f FILE`, or standard input (`-`, or
    nothing given and stdin not a terminal)."""
    text, path = getattr(args, name), args.file
    if text is not None and path is not None:
        raise InvalidArgument(f"give the {name} or -f FILE, not both", field="-f")
    if path is not None and path != "-":
        try:
            return Path(path).read_text()
        except OSError as exc:
            raise InvalidArgument(f"cannot read: {exc.strerror}", path=path) from None
    if path == "-" or text == "-" or (text is None and not sys.stdin.isatty()):
        return sys.stdin.read()
    if text is None:
        raise InvalidArgument(f"give the {name}, -f FILE, or pipe it on standard input",
                              field=name)
    return text


def confirm(question: str, assume_yes: bool) -> bool:
    """Ask on the terminal; without one (a script) only --yes proceeds."""
    if assume_yes:
        return True
    if not sys.stdin.isatty():
        raise InvalidArgument(f"{question} needs confirmation: pass --yes (no terminal to "
                              "ask on)", field="--yes")
    answer = input(f"{question} [y/N] ").strip().lower()
    return answer in ("y", "yes")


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
