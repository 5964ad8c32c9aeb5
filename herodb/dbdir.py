"""What a database directory says about itself besides its data: whether it is a HeroDB
database at all, and which server holds it (`server.json`, written by `herodb serve` once it
is bound and removed on a clean shutdown), so a second process that finds the database
locked can say where to ask instead."""
from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

from herodb.errors import DatabaseLocked, NotFound

DB_FILE = "herodb.duckdb"
SERVER_FILE = "server.json"


def is_database(path: str | Path) -> bool:
    return (Path(path) / DB_FILE).is_file()


def require_database(path: str | Path) -> None:
    """Refuse a directory that is not a HeroDB database (a mistyped --db, say)."""
    if not is_database(path):
        raise NotFound(f"{path} is not a HeroDB database (no {DB_FILE}); `herodb ingest` or "
                       "`herodb import` creates one")


def write_server_file(path: str | Path, address: str, *, tls: bool) -> Path:
    """Advertise the server holding the database at `path`."""
    target = Path(path) / SERVER_FILE
    tmp = target.with_suffix(".tmp")
    tmp.write_text(json.dumps({"address": address, "pid": os.getpid(), "tls": tls}))
    tmp.replace(target)
    return target


def remove_server_file(path: str | Path) -> None:
    target = Path(path) / SERVER_FILE
    if read_server_file(path).get("pid") == os.getpid():
        target.unlink(missing_ok=True)


def read_server_file(path: str | Path) -> dict[str, Any]:
    """The advertised server, or {} (no file, unreadable, or its process is gone)."""
    try:
        info = json.loads((Path(path) / SERVER_FILE).read_text())
        os.kill(int(info["pid"]), 0)
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    return info if isinstance(info, dict) else {}


def locked_error(path: str | Path, message: str) -> DatabaseLocked:
    """The error for a database another process holds, naming the holder when known."""
    match = re.search(r"PID (\d+)", message)
    pid = int(match.group(1)) if match else None
    server = read_server_file(path)
    if server and (pid is None or server.get("pid") == pid):
        scheme = "grpcs" if server.get("tls") else "grpc"
        return DatabaseLocked(
            f"database {path} is held by the HeroDB server at {server['address']} (PID "
            f"{server['pid']}); ask it with --server {server['address']} (Python: "
            f"herodb.connect('{scheme}://{server['address']}'))", holder=server)
    holder = f"process {pid}" if pid is not None else "another process"
    return DatabaseLocked(
        f"database {path} is locked by {holder} (one writer at a time); if that is a HeroDB "
        "server, ask it with --server HOST:PORT; readers can share it with read_only=True once "
        "no writer holds it", holder={"pid": pid} if pid is not None else {})
