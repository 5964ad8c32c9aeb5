"""herodb import: load a bundle as a new version of a scene."""
from __future__ import annotations

from herodb.commands._common import add_common, emit, open_db

NAME = "import"
HELP = "import a bundle written by `herodb export` (checksums verified; embedded only)"


def add_arguments(parser) -> None:
    parser.add_argument("bundle")
    parser.add_argument("--scene", default=None, help="scene name (default: the bundle's)")
    add_common(parser)


def run(args) -> int:
    with open_db(args, create=True) as db:
        name, version = db.import_scene(args.bundle, name=args.scene)
        emit({"scene": name, "version": version}, args)
    return 0
