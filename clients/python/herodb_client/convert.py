"""herodb.v1 messages to the client's dataclasses."""
from __future__ import annotations

from datetime import datetime
from typing import Any

import numpy as np
from google.protobuf import json_format
from google.protobuf.message import Message
from google.protobuf.timestamp_pb2 import Timestamp

from herodb_client import types as t
from herodb_client.pb import herodb_pb2 as pb


def _enum_name(enum: Any, value: int, prefix: str) -> str:
    return enum.Name(value)[len(prefix):].lower()


def layer(value: int) -> str:
    return _enum_name(pb.Layer, value, "LAYER_")


def _opt(msg: Message, name: str) -> Any:
    return getattr(msg, name) if msg.HasField(name) else None


def _time(ts: Timestamp) -> datetime | None:
    return ts.ToDatetime() if ts.seconds or ts.nanos else None


def xyz(p: pb.Point3) -> np.ndarray:
    return np.array([p.x, p.y, p.z], np.float64)


def scene_info(m: pb.SceneInfo) -> t.SceneInfo:
    return t.SceneInfo(
        m.name, m.scene_id, m.current_version,
        [t.SceneVersion(v.version, _time(v.created_at), v.source,
                        [t.EmbeddingSpace(s.model_id, s.dim, s.rows) for s in v.spaces])
         for v in m.versions],
        m.counted_version, dict(m.counts), _time(m.created_at))


def node(m: pb.Node) -> t.Node:
    return t.Node(m.id, layer(m.layer), m.label, _opt(m, "floor_id"), _opt(m, "room_id"),
                  xyz(m.position) if m.has_position else None,
                  json_format.MessageToDict(m.attributes))


def edge(m: pb.Edge) -> t.Edge:
    return t.Edge(m.src, m.dst, m.kind, _opt(m, "length"), _opt(m, "cost"),
                  _opt(m, "via_object"))


def search_hit(m: pb.SearchHit) -> t.SearchHit:
    return t.SearchHit(m.node_id, layer(m.layer), _opt(m, "floor_id"), _opt(m, "room_id"),
                       m.label, m.score)


def ground(m: pb.GroundResponse) -> t.GroundResult:
    return t.GroundResult(
        m.target, m.room_phrase if m.has_room_phrase else None,
        [t.RoomHit(r.room_id, r.label, r.score) for r in m.rooms],
        [t.ObjectHit(o.object_id, _opt(o, "room_id"), o.label, xyz(o.centroid).tolist(),
                     o.score, o.object_score) for o in m.objects])


def path(m: pb.PlanPathResponse) -> t.PathResult:
    """Either form: `pose_values` (asked for with `packed_poses`) or, from a server that
    predates it, `waypoints` and `poses`."""
    if m.waypoints or not m.pose_values:
        poses = np.array([(p.position.x, p.position.y, p.position.z, p.orientation.x,
                           p.orientation.y, p.orientation.z, p.orientation.w)
                          for p in m.poses], np.float64).reshape(-1, 7)
        waypoints = np.array([(w.x, w.y, w.z) for w in m.waypoints],
                             np.float64).reshape(-1, 3)
    else:
        # np.array reads the repeated field through the sequence protocol in one C loop
        # (about 3x faster than np.fromiter's element-by-element iteration)
        poses = np.array(m.pose_values, np.float64).reshape(-1, 7)
        waypoints = poses[:, :3].copy()
    return t.PathResult(
        m.reachable, m.length, m.cost, waypoints, list(m.node_ids),
        [t.Interaction(i.object_id, i.label, i.cost, i.node_id, xyz(i.position))
         for i in m.interactions],
        m.start_snap, m.goal_snap, m.refined, m.refine_failed, m.message, poses, m.frame_id)


def pose(m: pb.Pose) -> np.ndarray:
    o = m.orientation
    return np.array([m.position.x, m.position.y, m.position.z, o.x, o.y, o.z, o.w])


def floor_map(m: pb.FloorMap) -> t.FloorMap:
    shape = (m.height, m.width)
    return t.FloorMap(m.frame_id, m.floor_id, m.level, m.resolution, m.width, m.height,
                      pose(m.origin), np.frombuffer(m.data, np.int8).reshape(shape).copy(),
                      np.frombuffer(m.navigable, np.uint8).reshape(shape).astype(bool))


def stage(m: pb.StageProgress) -> t.StageProgress:
    return t.StageProgress(m.stage, m.fraction, m.done, m.total, m.message)


def job(m: pb.Job) -> t.Job:
    return t.Job(m.job_id, _enum_name(pb.JobKind, m.kind, "JOB_KIND_"),
                 _enum_name(pb.JobState, m.state, "JOB_STATE_"), m.scene, m.version, m.error,
                 m.error_code, [stage(s) for s in m.stages], m.frames, _time(m.created_at),
                 _time(m.started_at), _time(m.finished_at))


def set_point(msg: pb.Point3, value: Any) -> None:
    """Fill `msg` from an (x, y, z) (the server checks the values: the same error embedded
    and remote). A tuple or list of three is read as is (a robot's pose, every call: an
    array round trip costs more than the message); anything else goes through numpy."""
    if isinstance(value, (tuple, list)) and len(value) == 3:
        x, y, z = value
    else:
        x, y, z = np.asarray(value, np.float64).reshape(3).tolist()
    msg.x, msg.y, msg.z = float(x), float(y), float(z)
