"""herodb compact: drop all but the newest versions of a scene and the rows only they read."""
from __future__ import annotations

from herodb.commands._common import add_common, emit, open_db

NAME = "compact"
HELP = "keep only the newest N versions of a scene, reclaiming what older ones alone needed"


def add_arguments(parser) -> None:
    parser.add_argument("scene")
    parser.add_argument("--keep", type=int, required=True, metavar="N",
                        help="number of newest versions to keep (at least 1)")
    add_common(parser)


def run(args) -> int:
    with open_db(args) as db:
        dropped = db.compact(args.scene, args.keep)
        versions = next(s.versions for s in db.scenes() if s.name == args.scene)
        emit({"scene": args.scene, "dropped_versions": dropped["versions"],
              "deleted_rows": dropped["rows"], "versions": list(versions)}, args)
    return 0
