"""herodb render: a top-down PNG of a stored scene version (rooms, objects, obstacles, nav
graph, a planned path with the obstacles it moves)."""
from __future__ import annotations

from pathlib import Path

from herodb.commands._common import add_backend_arguments, emit, open_connection

NAME = "render"
HELP = "draw a stored scene top-down to a PNG (embedded with --db, remote with --server)"


def add_arguments(parser) -> None:
    parser.add_argument("scene", metavar="SCENE", help="scene name")
    parser.add_argument("--version", type=int, default=None, help="version (default: current)")
    parser.add_argument("--floor", type=int, default=None, metavar="N",
                        help="draw only the floor of level N (default: every floor)")
    parser.add_argument("--path", default=None, metavar="X,Y,Z:X,Y,Z",
                        help="plan and draw an interactive path between two points")
    parser.add_argument("--highlight", type=int, nargs="+", default=[], metavar="ID",
                        help="rooms, objects or nav nodes to highlight")
    parser.add_argument("--out", required=True, metavar="FILE.png", help="image to write")
    add_backend_arguments(parser)


def run(args) -> int:
    from herodb.render import parse_path

    path = parse_path(args.path) if args.path else None
    out = Path(args.out)
    with open_connection(args) as connection:
        png, result = connection.render_map(args.scene, level=args.floor, path=path,
                                            highlight=args.highlight, version=args.version)
    tmp = out.with_name(out.name + ".partial")
    tmp.write_bytes(png)
    tmp.replace(out)
    summary = {"out": str(out), "bytes": len(png)}
    if result is not None:
        summary.update(reachable=result.reachable, length=result.length,
                       moved=[f"{i.label} #{i.object_id}" for i in result.interactions])
    emit(summary, args)
    return 0
