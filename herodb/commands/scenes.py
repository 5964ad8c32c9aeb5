"""herodb scenes: list the scenes with their versions and per-layer counts."""
from __future__ import annotations

from herodb.commands._common import add_common, emit, open_db

NAME = "scenes"
HELP = "list scenes, their versions and per-layer row counts"


def add_arguments(parser) -> None:
    add_common(parser)


def run(args) -> int:
    with open_db(args) as db:
        emit([{"name": s.name, "scene_id": s.scene_id, "current_version": s.current_version,
               "versions": list(s.versions), "created_at": s.created_at, **s.counts}
              for s in db.scenes()], args)
    return 0
