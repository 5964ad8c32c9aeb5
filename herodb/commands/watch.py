"""herodb watch: print each new committed version of a scene as it commits (one line each)."""
from __future__ import annotations

import itertools
import json

from herodb.commands._common import add_backend_arguments, open_connection

NAME = "watch"
HELP = "follow a scene's change feed: one line per committed version"


def add_arguments(parser) -> None:
    parser.add_argument("scene")
    parser.add_argument("--from-version", type=int, default=0, metavar="N",
                        help="start after version N (default: after the current one)")
    parser.add_argument("--count", type=int, default=None, metavar="K",
                        help="stop after K versions (default: until interrupted)")
    add_backend_arguments(parser)


def run(args) -> int:
    with open_connection(args) as conn:
        changes = conn.watch(args.scene, args.from_version)
        for change in itertools.islice(changes, args.count):
            row = {"version": change.version, "ops": change.ops,
                   "changed_node_ids": change.changed_node_ids, "created_at": change.created_at}
            if args.format == "json":        # JSON lines: one object per version
                print(json.dumps(row, default=str), flush=True)
            else:
                print("\t".join(str(row[k]) if not isinstance(row[k], list) else
                                ",".join(map(str, row[k])) for k in row), flush=True)
    return 0
