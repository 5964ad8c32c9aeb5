"""herodb ground: "find the X in the Y": rooms first, then the objects in them."""
from __future__ import annotations

from herodb.commands._common import add_backend_arguments, emit, open_connection

NAME = "ground"
HELP = "ground an instruction to rooms and objects (embedded with --db, remote with --server)"


def add_arguments(parser) -> None:
    parser.add_argument("text", help='the instruction, e.g. "find the table in the kitchen"')
    parser.add_argument("--scene", help="scene name (default: the only scene)")
    parser.add_argument("--k-rooms", type=int, default=3)
    parser.add_argument("--k-objects", type=int, default=5)
    parser.add_argument("--space", help="embedding space (model id)")
    add_backend_arguments(parser)


def run(args) -> int:
    with open_connection(args) as conn:
        emit(conn.ground(args.scene, args.text, k_rooms=args.k_rooms,
                         k_objects=args.k_objects, space=args.space), args)
    return 0
