"""herodb delete: delete a scene, or one version of it (vector rows are reclaimed too)."""
from __future__ import annotations

from herodb.commands._common import add_backend_arguments, confirm, emit, open_connection

NAME = "delete"
HELP = "delete a scene or one of its versions (asks first unless --yes; --db or --server)"


def add_arguments(parser) -> None:
    parser.add_argument("scene")
    parser.add_argument("--version", type=int, default=None, help="delete only this version")
    parser.add_argument("-y", "--yes", action="store_true", help="do not ask")
    add_backend_arguments(parser)


def run(args) -> int:
    what = f"scene {args.scene!r}" + (f" version {args.version}" if args.version is not None else "")
    with open_connection(args, write=True) as conn:
        if not confirm(f"delete {what} of {conn}?", args.yes):
            print("nothing deleted")
            return 1
        result = conn.delete(args.scene, args.version)
    emit({"deleted": args.scene, "version": args.version,
          "remaining_versions": result.remaining_versions}, args)
    return 0
