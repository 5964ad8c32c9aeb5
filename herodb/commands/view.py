"""herodb view: a 3D view of a stored scene in the browser (viser)."""
from __future__ import annotations

import time

from herodb.commands._common import add_db_argument, open_db

NAME = "view"
HELP = "serve a 3D browser view of a scene (search, click-to-plan, follows new versions)"


def add_arguments(parser) -> None:
    add_db_argument(parser)
    parser.add_argument("--scene", default=None, help="scene name (default: the only scene)")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8080)
    parser.add_argument("--poll", type=float, default=1.0, metavar="S",
                        help="seconds between checks for a new version")


def run(args) -> int:
    from herodb.viewer import Viewer

    with open_db(args) as db:
        viewer = Viewer(db, args.scene, host=args.host, port=args.port, poll=args.poll)
        print(f"viewing {viewer.scene.name} v{viewer.scene.version} at "
              f"http://{args.host}:{viewer.port}/ (Ctrl-C to stop)", flush=True)
        try:
            while True:
                time.sleep(3600)
        finally:
            viewer.stop()
