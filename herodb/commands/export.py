"""herodb export: write a scene version as a self-describing bundle directory, or with --as
as coloured points (PLY), a GLB with the layers as named nodes, or GeoJSON outlines."""
from __future__ import annotations

from pathlib import Path

from herodb.commands._common import add_common, emit, open_db

NAME = "export"
HELP = ("export a scene version as a bundle (Parquet tables, vectors, manifest with checksums; "
        "embedded only: no RPC carries bundles)")


def add_arguments(parser) -> None:
    parser.add_argument("scene")
    parser.add_argument("out", help="bundle directory to create (or the file, with --as)")
    parser.add_argument("--version", type=int, default=None)
    parser.add_argument("--as", dest="as_format", choices=("ply", "glb", "geojson"),
                        default=None, help="write this file format instead of a bundle")
    add_common(parser)


def run(args) -> int:
    with open_db(args, read_only=True) as db:
        if args.as_format is None:
            path = db.export_scene(args.scene, args.out, version=args.version)
            emit({"scene": args.scene, "bundle": str(path)}, args)
            return 0
        from herodb.export_formats import export_as
        path = export_as(db.scene(args.scene, args.version), Path(args.out), args.as_format)
        emit({"scene": args.scene, "out": str(path), "as": args.as_format}, args)
    return 0
