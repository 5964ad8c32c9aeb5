"""herodb view: a 3D view of a stored scene in the browser (viser), embedded or from a
server; it follows new versions through the change feed (WatchScene)."""
from __future__ import annotations

import threading

from herodb.commands._common import add_backend_arguments, open_connection

NAME = "view"
HELP = ("serve a 3D browser view of a scene (search, click-to-plan, follows new versions; "
        "--db DIR or --server HOST:PORT)")


def add_arguments(parser) -> None:
    parser.add_argument("--scene", default=None, help="scene name (default: the only scene)")
    parser.add_argument("--host", default="127.0.0.1", help="address the page is served on")
    parser.add_argument("--port", type=int, default=8080, help="port the page is served on")
    add_backend_arguments(parser, output=False)


def run(args) -> int:
    from herodb.viewer import Viewer

    # embedded, the directory is opened read-only: other readers may use it meanwhile, but no
    # other process can write it until the view stops (DuckDB's one-writer rule); to see
    # another writer's versions live, view through the server that writes them
    with open_connection(args) as connection:
        viewer = Viewer(connection, args.scene, host=args.host, port=args.port)
        print(f"viewing {viewer.data.name} v{viewer.data.version} at "
              f"http://{args.host}:{viewer.port}/ (Ctrl-C to stop)", flush=True)
        try:
            threading.Event().wait()
        finally:
            viewer.stop()
    return 0
