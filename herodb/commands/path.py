"""herodb path: interaction-aware shortest path between two places of a scene."""
from __future__ import annotations

from herodb.commands._common import add_backend_arguments, emit, open_connection, parse_point

NAME = "path"
HELP = "plan a path, moving obstacles where it pays (embedded with --db, remote with --server)"


def add_arguments(parser) -> None:
    parser.add_argument("--scene", help="scene name (default: the only scene)")
    parser.add_argument("--from", dest="start", required=True, metavar="X,Y,Z|ID|TEXT",
                        help="start: a point, a node id, or a text to ground")
    parser.add_argument("--to", dest="goal", required=True, metavar="X,Y,Z|ID|TEXT",
                        help="goal: a point, a node id, or a text to ground")
    parser.add_argument("--static", action="store_true", help="never move obstacles")
    parser.add_argument("--refine", action="store_true",
                        help="refine the polyline with OMPL in the floor map")
    parser.add_argument("--refine-seed", type=int, metavar="N", help="with --refine: the seed (>= 0) of "
                        "OMPL's random numbers, for a repeatable refined path")
    parser.add_argument("--max-interactions", type=int, help="move at most this many")
    parser.add_argument("--forbid", action="append", default=[], metavar="LABEL",
                        help="never move objects of this category (repeatable)")
    parser.add_argument("--cost-scale", type=float, help="multiply interaction costs")
    add_backend_arguments(parser)


def run(args) -> int:
    options = {}
    if args.max_interactions is not None:
        options["max_interactions"] = args.max_interactions
    if args.forbid:
        options["forbidden_categories"] = args.forbid
    if args.cost_scale is not None:
        options["cost_scale"] = args.cost_scale
    if args.refine_seed is not None:
        options["refine_seed"] = args.refine_seed
    with open_connection(args) as conn:
        emit(conn.plan_path(args.scene, parse_point(args.start, "--from"),
                            parse_point(args.goal, "--to"), interactive=not args.static,
                            refine=args.refine, **options), args)
    return 0
