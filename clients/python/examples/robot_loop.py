"""A robot's loop against a HeroDB server: ground an instruction, plan a path to the object,
follow it (a simulated base moving at a fixed speed, pausing to push each obstacle the plan
moves), and report how it went.

    python clients/python/examples/robot_loop.py --server 127.0.0.1:50051 --scene house \
        --start 0.5,1.5,0 "find the bed in the bedroom" [--token-file F] [--tls-ca CA]
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from herodb_client import Client, HeroDBClientError, PathResult


def follow(path: PathResult, speed: float, dt: float, push_time: float) -> np.ndarray:
    """Drive along the waypoints; returns where the robot stopped."""
    position = path.waypoints[0].copy()
    pushes = {tuple(np.round(i.position, 3)): i for i in path.interactions}
    for target in path.waypoints[1:]:
        while (gap := np.linalg.norm(target - position)) > 1e-6:
            position += (target - position) * min(1.0, speed * dt / gap)
            time.sleep(dt)
        moved = pushes.pop(tuple(np.round(target, 3)), None)
        if moved is not None:
            print(f"  pushing {moved.label} (object {moved.object_id}, cost {moved.cost:.1f} m)")
            time.sleep(push_time)
    return position


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("instruction")
    p.add_argument("--server", default="127.0.0.1:50051")
    p.add_argument("--scene")
    p.add_argument("--start", required=True, help="X,Y,Z of the robot")
    p.add_argument("--token")
    p.add_argument("--token-file")
    p.add_argument("--tls-ca")
    p.add_argument("--static", action="store_true", help="never move obstacles")
    p.add_argument("--refine", action="store_true")
    p.add_argument("--speed", type=float, default=5.0, help="m/s of the simulated base")
    args = p.parse_args(argv)
    token = args.token or (open(args.token_file).read().split()[0] if args.token_file else None)
    start = np.array([float(v) for v in args.start.split(",")])

    with Client(args.server, token=token, root_certificates=args.tls_ca, timeout=10) as db:
        try:
            g = db.ground(args.scene, args.instruction)
            if not g.objects:
                print(f"nothing matches {g.target!r}")
                return 1
            best = g.objects[0]
            room = f" in room {best.room_id}" if best.room_id is not None else ""
            print(f"target: {best.label} (object {best.object_id}{room}, score {best.score:.2f})")
            path = db.plan_path(args.scene, start, best.centroid, interactive=not args.static,
                                refine=args.refine, timeout=5)
        except HeroDBClientError as exc:
            print(f"HeroDB refused: {exc}", file=sys.stderr)
            return 2
    if not path.reachable:
        print(f"unreachable: {path.message}")
        return 1
    print(f"plan: {len(path.waypoints)} waypoints, {path.length:.2f} m, cost {path.cost:.2f}, "
          f"moving {len(path.interactions)} obstacle(s){', refined' if path.refined else ''}")
    t0 = time.monotonic()
    end = follow(path, args.speed, dt=0.02, push_time=0.2)
    error = float(np.linalg.norm(end[:2] - np.asarray(best.centroid)[:2]))
    print(f"arrived in {time.monotonic() - t0:.1f} s, {error:.2f} m from the {best.label} "
          f"({'success' if error <= 1.5 else 'too far'}: success is within 1.5 m)")
    return 0 if error <= 1.5 else 1


if __name__ == "__main__":
    sys.exit(main())
