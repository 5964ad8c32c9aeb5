"""herodb export: write a scene version as a self-describing bundle directory."""
from __future__ import annotations

from herodb.commands._common import add_common, emit, open_db

NAME = "export"
HELP = ("export a scene version as a bundle (Parquet tables, vectors, manifest with checksums; "
        "embedded only: no RPC carries bundles)")


def add_arguments(parser) -> None:
    parser.add_argument("scene")
    parser.add_argument("out", help="bundle directory to create")
    parser.add_argument("--version", type=int, default=None)
    add_common(parser)


def run(args) -> int:
    with open_db(args, read_only=True) as db:
        path = db.export_scene(args.scene, args.out, version=args.version)
        emit({"scene": args.scene, "bundle": str(path)}, args)
    return 0
