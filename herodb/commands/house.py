"""herodb house: generate a procedural house, draw it top-down with its ground truth and scan
trajectory, optionally save it (reloadable as a `synthetic` source), and print a summary."""
from __future__ import annotations

from herodb.output import add_format_argument, render

NAME = "house"
HELP = "generate a procedural house with movable obstacles, plot it and summarise it"


def add_arguments(parser) -> None:
    parser.add_argument("--seed", type=int, required=True)
    parser.add_argument("--rooms", default="3-10", help="rooms per floor: N or LO-HI (default 3-10)")
    parser.add_argument("--floors", type=int, default=1, choices=(1, 2, 3))
    parser.add_argument("--mode", default="non-blocking", choices=("non-blocking", "blocking", "mixed"))
    parser.add_argument("--obstacles", type=int, default=None, help="movable obstacles (default: 2-5)")
    parser.add_argument("--lookalikes", type=int, default=None, help="fixed look-alikes (default: 1-2)")
    parser.add_argument("--out", required=True, metavar="PNG", help="top-down figure to write")
    parser.add_argument("--save", default=None, metavar="DIR", help="write house.json + ground_truth.json")
    parser.add_argument("--no-trajectory", action="store_true", help="leave the scan path off the figure")
    add_format_argument(parser)


def run(args) -> int:
    from ingest.sources.synthetic import generate_house, save, scan_trajectory
    from ingest.sources.synthetic.ground_truth import describe
    from ingest.sources.synthetic.source import _typed
    from ingest.sources.synthetic.topdown import plot_house

    rooms = _typed({"rooms": args.rooms}, "--rooms")["rooms"]
    house = generate_house(args.seed, rooms=rooms, floors=args.floors, mode=args.mode,
                           obstacles=args.obstacles, lookalikes=args.lookalikes)
    poses = None if args.no_trajectory else scan_trajectory(house)
    plot_house(house, args.out, poses)
    if args.save:
        save(house, args.save)
    info = describe(house)
    info.update(figure=str(args.out), saved=args.save, frames=None if poses is None else len(poses))
    if args.format == "json":
        print(render(info, "json"))
        return 0
    head = {k: v for k, v in info.items() if k not in ("room_list", "obstacles", "params")}
    print(render(head, args.format))
    print(render(info["room_list"], args.format))
    print(render(info["obstacles"], args.format))
    return 0
