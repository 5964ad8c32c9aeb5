"""herodb export-dsg: one scene version as a Spark-DSG file `spark_dsg` loads."""
from __future__ import annotations

from pathlib import Path

from herodb.commands._common import add_common, emit, open_db

NAME = "export-dsg"
HELP = "export a scene version as a Spark-DSG file (JSON for .json, else binary)"


def add_arguments(parser) -> None:
    parser.add_argument("scene", metavar="SCENE")
    parser.add_argument("out", metavar="OUT", help="file to write (.json: JSON)")
    parser.add_argument("--version", type=int, default=None, help="default: current")
    add_common(parser)


def run(args) -> int:
    from herodb.dsg import export_dsg

    with open_db(args, read_only=True) as db:
        out = export_dsg(db.scene(args.scene, args.version), Path(args.out))
    emit({"scene": args.scene, "out": str(out)}, args)
    return 0
