"""herodb delete: delete a scene, or one version of it (vector rows are reclaimed too)."""
from __future__ import annotations

from herodb.commands._common import add_common, emit, open_db

NAME = "delete"
HELP = "delete a scene or one of its versions"


def add_arguments(parser) -> None:
    parser.add_argument("scene")
    parser.add_argument("--version", type=int, default=None, help="delete only this version")
    add_common(parser)


def run(args) -> int:
    with open_db(args) as db:
        if args.version is None:
            db.delete_scene(args.scene)
        else:
            db.delete_version(args.scene, args.version)
        emit({"deleted": args.scene, "version": args.version}, args)
    return 0
