"""herodb import-dsg: a Spark-DSG scene graph (Hydra's, JSON or binary) as a scene version."""
from __future__ import annotations

from pathlib import Path

from herodb.commands._common import add_common, emit, open_db

NAME = "import-dsg"
HELP = "import a Spark-DSG file (objects, places as nav graph, rooms, buildings)"


def add_arguments(parser) -> None:
    parser.add_argument("file", metavar="FILE", help="Spark-DSG file (.json or binary)")
    parser.add_argument("--scene", required=True, help="scene to commit it to")
    add_common(parser)


def run(args) -> int:
    from herodb.dsg import import_dsg

    with open_db(args, create=True) as db:
        version = import_dsg(db, Path(args.file), args.scene)
        scene = db.scene(args.scene, version)
        dsg = scene.stats.get("dsg", {})
        emit({"scene": args.scene, "version": version, **scene.counts(),
              "skipped": dsg.get("skipped", {}),
              "floor_map_sources": dsg.get("floor_maps", {})}, args)
    return 0
