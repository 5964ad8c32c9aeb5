"""herodb update: apply typed ops (docs/store.md) to a scene as one new version."""
from __future__ import annotations

import argparse
import json

from herodb.commands._common import add_backend_arguments, emit, open_connection

NAME = "update"
HELP = "apply typed ops (move_object, set_movable, ...) to a scene as one new version"


def _op(text: str) -> dict:
    try:
        op = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not JSON ({exc}): {text!r}") from None
    if not isinstance(op, dict):
        raise argparse.ArgumentTypeError(f"an op is a JSON object, got {text!r}")
    return op


def add_arguments(parser) -> None:
    parser.add_argument("scene")
    parser.add_argument("--op", action="append", type=_op, required=True, metavar="JSON",
                        help='one op, e.g. \'{"op": "set_movable", "object_id": 12, '
                             '"movable": false}\'; repeatable, applied in order')
    parser.add_argument("--expected-version", type=int, default=None, metavar="N",
                        help="refuse (Aborted) unless the scene is at version N")
    add_backend_arguments(parser)


def run(args) -> int:
    with open_connection(args, write=True) as conn:
        version = conn.update(args.scene, args.op, expected_version=args.expected_version)
        feed = conn.watch(args.scene, from_version=version - 1)   # an update follows version 1
        try:
            change = next(feed)
        finally:
            feed.close()
    emit({"scene": args.scene, "version": change.version, "ops": change.ops,
          "changed_node_ids": change.changed_node_ids}, args)
    return 0
