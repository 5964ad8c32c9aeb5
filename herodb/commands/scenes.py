"""herodb scenes: list the scenes with their versions and per-layer counts."""
from __future__ import annotations

from herodb.commands._common import add_backend_arguments, emit, open_connection

NAME = "scenes"
HELP = "list scenes, their versions and per-layer row counts (--db or --server)"


def add_arguments(parser) -> None:
    add_backend_arguments(parser)


def run(args) -> int:
    with open_connection(args) as conn:
        emit([{"name": s.name, "scene_id": s.scene_id, "current_version": s.current_version,
               "versions": [v.version for v in s.versions], "created_at": s.created_at,
               **s.counts} for s in conn.scenes()], args)
    return 0
