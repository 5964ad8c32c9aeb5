"""herodb search: top-k nodes of a scene by similarity to a text or a vector."""
from __future__ import annotations

from herodb.commands._common import add_backend_arguments, emit, open_connection
from herodb.errors import InvalidArgument
from herodb.scene import SEARCH_LAYERS

NAME = "search"
HELP = "search a scene's nodes by text or vector (embedded with --db, remote with --server)"


def add_arguments(parser) -> None:
    parser.add_argument("text", nargs="?", help="query text")
    parser.add_argument("--vector", help="query vector as comma-separated numbers")
    parser.add_argument("--scene", help="scene name (default: the only scene)")
    parser.add_argument("--layer", choices=SEARCH_LAYERS, help="only this layer")
    parser.add_argument("-k", type=int, default=10, help="number of hits")
    parser.add_argument("--mode", choices=("vector", "text", "hybrid"), default="vector",
                        help="vector: embed the text; text: full-text; hybrid: both fused")
    parser.add_argument("--floor", type=int, dest="floor_id", help="only this floor id")
    parser.add_argument("--room", type=int, dest="room_id", help="only this room id")
    parser.add_argument("--space", help="embedding space (model id)")
    add_backend_arguments(parser)


def run(args) -> int:
    vector = None
    if args.vector:
        try:
            vector = [float(v) for v in args.vector.split(",")]
        except ValueError:
            raise InvalidArgument("expected comma-separated numbers", field="--vector") from None
    if not args.text and vector is None:
        raise InvalidArgument("give a query text or --vector", field="text")
    with open_connection(args) as conn:
        emit(conn.search(args.scene, args.text, vector, layer=args.layer, k=args.k,
                         floor_id=args.floor_id, room_id=args.room_id, space=args.space,
                         mode=args.mode), args)
    return 0
