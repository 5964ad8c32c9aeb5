"""HeroDB answers as ROS 2 messages, without ROS: a floor's occupancy grid as
nav_msgs/OccupancyGrid and a planned path as nav_msgs/Path, printed as JSON dicts whose keys are
the message fields (feed them to `rosidl_runtime_py.set_message_fields(msg, d)` or a rosbridge).

    python clients/python/examples/ros_messages.py --server 127.0.0.1:50051 --scene house \
        --from 0.5,1.5,0 --to 7.5,1.5,0 [--token-file F] [--out DIR]

Field mapping:
  FloorMap.frame_id -> header.frame_id     resolution/width/height -> info.*
  FloorMap.origin (x, y, z, qx, qy, qz, qw) -> info.origin (geometry_msgs/Pose)
  FloorMap.data (height x width int8, -1/0/100, row 0 at the origin) -> data (row-major)
  PathResult.poses (N x 7, each facing the next waypoint) -> poses[i].pose
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from herodb_client import Client, HeroDBClientError, ros


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--server", default="127.0.0.1:50051")
    p.add_argument("--scene")
    p.add_argument("--floor-id", type=int, help="floor node id (default: the lowest floor)")
    p.add_argument("--from", dest="start", required=True, help="X,Y,Z")
    p.add_argument("--to", dest="goal", required=True, help="X,Y,Z")
    p.add_argument("--token")
    p.add_argument("--token-file")
    p.add_argument("--out", help="write occupancy_grid.json and path.json here")
    args = p.parse_args(argv)
    token = args.token or (Path(args.token_file).read_text().split()[0] if args.token_file
                           else None)
    start, goal = (tuple(float(v) for v in s.split(",")) for s in (args.start, args.goal))
    try:
        with Client(args.server, token=token) as client:
            grid = ros.occupancy_grid(client.get_floor_map(args.scene, args.floor_id))
            path = ros.path(client.plan_path(args.scene, start, goal))
    except HeroDBClientError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    info = grid["info"]
    cells = grid["data"]
    print(f"nav_msgs/OccupancyGrid in {grid['header']['frame_id']!r}: {info['width']} x "
          f"{info['height']} cells of {info['resolution']} m, origin "
          f"{info['origin']['position']}; {cells.count(100)} occupied, {cells.count(0)} free, "
          f"{cells.count(-1)} unknown")
    print(f"nav_msgs/Path: {len(path['poses'])} poses")
    for stamped in path["poses"]:
        pos, q = stamped["pose"]["position"], stamped["pose"]["orientation"]
        print(f"  ({pos['x']:.2f}, {pos['y']:.2f}, {pos['z']:.2f})  q = ({q['x']:.3f}, "
              f"{q['y']:.3f}, {q['z']:.3f}, {q['w']:.3f})")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "occupancy_grid.json").write_text(json.dumps(grid))
        (out / "path.json").write_text(json.dumps(path, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
