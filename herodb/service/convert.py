"""Store results to herodb.v1 messages (and the few lookups that shape them)."""
from __future__ import annotations

import itertools
import json
import math
from collections import defaultdict
from datetime import datetime, timezone
from typing import Any

import numpy as np
import pyarrow as pa
from google.protobuf import struct_pb2, timestamp_pb2

from herodb import ros
from herodb.errors import InvalidArgument
from herodb.model import SEARCH_LAYERS
from herodb.schema import NODE_LAYERS
from herodb.service.jobs import JobStatus, Stage
from herodb_client.pb import herodb_pb2 as pb
from planner.poses import pose_rows

LAYER_ENUM = {name: getattr(pb, f"LAYER_{name.upper()}") for name in SEARCH_LAYERS}
_JOB_STATE = {"queued": pb.JOB_STATE_QUEUED, "running": pb.JOB_STATE_RUNNING,
              "succeeded": pb.JOB_STATE_SUCCEEDED, "failed": pb.JOB_STATE_FAILED,
              "cancelled": pb.JOB_STATE_CANCELLED, "lost": pb.JOB_STATE_LOST}
_JOB_KIND = {"path": pb.JOB_KIND_INGEST_PATH, "frames": pb.JOB_KIND_INGEST_FRAMES}


def timestamp(value: datetime | float | None) -> timestamp_pb2.Timestamp | None:
    if value is None:
        return None
    ts = timestamp_pb2.Timestamp()
    if isinstance(value, datetime):
        value = (value if value.tzinfo else value.replace(tzinfo=timezone.utc)).timestamp()
    ts.FromNanoseconds(int(value * 1e9))
    return ts


def point(xyz: Any) -> pb.Point3:
    x, y, z = (float(v) for v in np.asarray(xyz, np.float64).reshape(3))
    return pb.Point3(x=x, y=y, z=z)


# -- scenes ---------------------------------------------------------------------------------
def versions_by_scene(db, redact: bool = False) -> dict[int, list[pb.SceneVersion]]:
    """Committed versions per scene id; `redact` shows a source path by its last part only
    (what a read token may know of the server's file system)."""
    rows = db.cursor().execute(
        "SELECT scene_id, version, created_at, source, embeddings FROM store.scene_versions "
        "WHERE status = 'committed' ORDER BY scene_id, version").fetchall()
    out: dict[int, list[pb.SceneVersion]] = defaultdict(list)
    for sid, version, created, source, spaces in rows:
        out[int(sid)].append(pb.SceneVersion(
            version=int(version), created_at=timestamp(created),
            source=_redacted(source or "") if redact else source or "",
            spaces=[pb.EmbeddingSpace(model_id=s["model_id"], dim=int(s["dim"]),
                                      rows=int(s.get("rows", 0)))
                    for s in json.loads(spaces or "[]")]))
    return out


def _redacted(source: str) -> str:
    if source.startswith("synthetic:") or ("/" not in source and "\\" not in source):
        return source
    return source.replace("\\", "/").rstrip("/").rsplit("/", 1)[-1]


def scene_info(info, versions: list[pb.SceneVersion], counted: int,
               counts: dict[str, int]) -> pb.SceneInfo:
    return pb.SceneInfo(name=info.name, scene_id=info.scene_id,
                        current_version=info.current_version, versions=versions,
                        counted_version=counted, counts={k: int(v) for k, v in counts.items()},
                        created_at=timestamp(info.created_at))


# -- nodes ----------------------------------------------------------------------------------
def count_nodes(scene, where: str, args: list) -> int:
    return int(scene.db.cursor().execute(
        f"SELECT count(*) FROM store.nodes WHERE scene_id = ? AND version = ? AND {where}",
        [scene.scene_id, scene.version, *args]).fetchall()[0][0])


def nodes(scene, where: str, args: list, limit: int | None = None, offset: int = 0
          ) -> list[pb.Node]:
    """Nodes of the `store.nodes` view matching `where`, ordered by id, with every column of
    their layer row as attributes."""
    page = f" LIMIT {int(limit)} OFFSET {int(offset)}" if limit is not None else ""
    rows = scene.db.cursor().execute(
        "SELECT node_id, layer, label, floor_id, room_id, position FROM store.nodes WHERE "
        f"scene_id = ? AND version = ? AND {where} ORDER BY node_id{page}",
        [scene.scene_id, scene.version, *args]).fetchall()
    return _node_messages(rows, _attributes(scene, rows))


def _node_messages(rows: list, attrs: dict[tuple[str, int], dict]) -> list[pb.Node]:
    out = []
    for node_id, layer, label, floor_id, room_id, position in rows:
        n = pb.Node(id=int(node_id), layer=LAYER_ENUM[layer], label=label or "",
                    attributes=_struct(attrs.get((layer, int(node_id)), {})))
        if floor_id is not None:
            n.floor_id = int(floor_id)
        if room_id is not None:
            n.room_id = int(room_id)
        if position is not None and len(position) == 3 and None not in position:
            n.position.CopyFrom(point(position))
            n.has_position = True
        out.append(n)
    return out


def _attributes(scene, rows: list, every: bool = False) -> dict[tuple[str, int], dict]:
    """Layer rows of the nodes in `rows` (`every`: all rows of those layers) by (layer, id)."""
    by_layer: dict[str, list[int]] = defaultdict(list)
    for row in rows:
        by_layer[row[1]].append(int(row[0]))
    out = {}
    for layer, ids in by_layer.items():
        table, idc = NODE_LAYERS[layer][0], NODE_LAYERS[layer][1]
        among = "" if every else f" AND {idc} IN ({','.join('?' * len(ids))})"
        data = scene.db.cursor().sql(
            f"SELECT * EXCLUDE (scene_id, version) FROM store.{table} WHERE scene_id = ? AND "
            f"version = ?{among}",
            params=[scene.scene_id, scene.version, *([] if every else ids)]
        ).to_arrow_table().to_pylist()
        out.update({(layer, int(r[idc])): r for r in data})
    return out


class NodeIndex:
    """Every node of one committed version as its serialized `pb.Node` (what `nodes` gives),
    keyed by id: sorted ids, offsets and one bytes buffer, so its memory is the wire size of
    the version's nodes (built once per version through `Database.derived`)."""

    def __init__(self, scene) -> None:
        rows = scene.db.cursor().execute(
            "SELECT node_id, layer, label, floor_id, room_id, position FROM store.nodes "
            "WHERE scene_id = ? AND version = ? ORDER BY node_id",
            [scene.scene_id, scene.version]).fetchall()
        blobs = [n.SerializeToString() for n in
                 _node_messages(rows, _attributes(scene, rows, every=True))]
        self.ids = np.array([int(r[0]) for r in rows], np.int64)
        self.offsets = np.concatenate([[0], np.cumsum([len(b) for b in blobs], dtype=np.int64)])
        self.data = b"".join(blobs)

    @classmethod
    def of(cls, scene) -> "NodeIndex":
        return scene.db.derived.get(scene.scene_id, scene.version, "node_index",
                                    lambda: cls(scene))

    def nodes(self, ids) -> list[pb.Node]:
        """The nodes of `ids` that exist, ordered by id (as `nodes(..., "node_id IN ...")`)."""
        wanted = np.unique(np.asarray(list(ids), np.int64))
        lo = np.searchsorted(self.ids, wanted, "left").tolist()
        hi = np.searchsorted(self.ids, wanted, "right").tolist()
        at = self.offsets
        return [pb.Node.FromString(self.data[int(at[i]):int(at[i + 1])])
                for a, b in zip(lo, hi) for i in range(a, b)]


def _struct(values: dict) -> struct_pb2.Struct:
    s = struct_pb2.Struct()
    s.update({k: _json_value(v) for k, v in values.items()})
    return s


def _json_value(v: Any) -> Any:
    if isinstance(v, (list, tuple)):
        return [_json_value(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, bytes):
        return None
    return v


def edge(src, dst, kind, length, cost, via) -> pb.Edge:
    e = pb.Edge(src=int(src), dst=int(dst), kind=kind)
    if length is not None and math.isfinite(length):
        e.length = float(length)
    if cost is not None and math.isfinite(cost):
        e.cost = float(cost)
    if via is not None:
        e.via_object = int(via)
    return e


class EdgeIndex:
    """The edges of one committed version for walking: columns as arrays (kinds coded) and,
    per node, its edge rows in compressed form (about 40 bytes an edge, built once per
    version through `Database.derived`)."""

    def __init__(self, table: pa.Table) -> None:
        self.src = table["src"].to_numpy().astype(np.int64)
        self.dst = table["dst"].to_numpy().astype(np.int64)
        kinds = table["kind"].dictionary_encode().combine_chunks()
        self.kinds = kinds.dictionary.to_pylist()
        self.kind = kinds.indices.to_numpy(zero_copy_only=False)
        self.length, self.cost, self.via = (   # NaN: none
            table[c].to_numpy(zero_copy_only=False).astype(np.float64)
            for c in ("length", "cost", "via_object"))
        ends = np.concatenate([self.src, self.dst])
        order = np.argsort(ends, kind="stable")
        self.rows = np.concatenate([np.arange(len(self.src))] * 2)[order]
        self.nodes, self.start = np.unique(ends[order], return_index=True)
        self.start = np.append(self.start, len(ends))

    @classmethod
    def of(cls, scene) -> "EdgeIndex":
        return scene.db.derived.get(scene.scene_id, scene.version, "edge_index",
                                    lambda: cls(scene.table("edges")))

    def rows_of(self, node: int, kinds: set[int] | None) -> list[int]:
        """Edge rows touching `node` (of the coded `kinds`; None: all), in stored order."""
        at = int(np.searchsorted(self.nodes, node))
        if at == len(self.nodes) or self.nodes[at] != node:
            return []
        rows = self.rows[self.start[at]:self.start[at + 1]]
        if kinds is not None:
            rows = rows[np.isin(self.kind[rows], list(kinds))]
        return rows.tolist()

    def edge(self, i: int) -> pb.Edge:
        via = self.via[i]
        return edge(self.src[i], self.dst[i], self.kinds[self.kind[i]], self.length[i],
                    self.cost[i], None if math.isnan(via) else via)


def bfs(scene, start: int, depth: int, kinds: set[str], max_nodes: int):
    """Per hop: (node ids first reached, edges reaching or joining them, truncated)."""
    index = EdgeIndex.of(scene)
    codes = {i for i, k in enumerate(index.kinds) if k in kinds} if kinds else None
    adjacent: dict[int, list[int]] = {}

    def rows_of(node: int) -> list[int]:
        if node not in adjacent:
            adjacent[node] = index.rows_of(node, codes)
        return adjacent[node]

    def other(i: int, u: int) -> int:
        a, b = int(index.src[i]), int(index.dst[i])
        return b if a == u else a

    seen, frontier, used = {start}, [start], set()
    hops = [([start], [], False)]
    for _ in range(depth):
        fresh, truncated = [], False
        for u in frontier:
            for i in rows_of(u):
                v = other(i, u)
                if v not in seen:
                    if len(seen) >= max_nodes:
                        truncated = True
                        continue
                    seen.add(v)
                    fresh.append(v)
        fresh_set = set(fresh)
        edges = []
        for v in fresh:
            for i in rows_of(v):
                a, b = int(index.src[i]), int(index.dst[i])
                if i not in used and a in seen and b in seen and (a in fresh_set or
                                                                  b in fresh_set):
                    used.add(i)
                    edges.append(index.edge(i))
        if not fresh:
            break
        hops.append((sorted(fresh), edges, truncated))
        frontier = fresh
        if truncated:
            break
    return hops


# -- search, grounding, paths ---------------------------------------------------------------
def search_response(table: pa.Table) -> pb.SearchResponse:
    """Hits added in place, read column by column (no per-row dicts, no message copies)."""
    resp = pb.SearchResponse()
    add = resp.hits.add
    columns = [table.column(c).to_pylist() for c in ("node_id", "layer", "label", "floor_id",
                                                      "room_id", "score")]
    for node_id, layer, label, floor_id, room_id, score in zip(*columns):
        h = add(node_id=node_id, layer=LAYER_ENUM[layer], label=label or "", score=score)
        if floor_id is not None:
            h.floor_id = floor_id
        if room_id is not None:
            h.room_id = room_id
    return resp


def ground_response(g) -> pb.GroundResponse:
    objects = []
    for o in g.objects:
        hit = pb.ObjectHit(object_id=int(o.object_id), label=o.label or "",
                           centroid=point(o.centroid), score=float(o.score),
                           object_score=float(o.object_score))
        if o.room_id is not None:
            hit.room_id = int(o.room_id)
        objects.append(hit)
    return pb.GroundResponse(
        target=g.target, room_phrase=g.room_phrase or "", has_room_phrase=g.room_phrase is not None,
        rooms=[pb.RoomHit(room_id=int(r.room_id), label=r.label or "", score=float(r.score))
               for r in g.rooms], objects=objects)


def endpoint(e: pb.Endpoint, field: str) -> Any:
    which = e.WhichOneof("where")
    if which == "node_id":
        return int(e.node_id)
    if which == "point":
        return (e.point.x, e.point.y, e.point.z)
    if which == "text":
        return e.text
    raise InvalidArgument("give a node id, a point or a text", field=field)


def path_response(r, packed: bool = False) -> pb.PlanPathResponse:
    """packed: the poses as one flat `pose_values` array (what the request's `packed_poses`
    asks for). Otherwise repeated fields filled in place from plain floats (one message built
    per element, none copied: building nested messages and copying them in cost more than the
    path search)."""
    resp = pb.PlanPathResponse(
        reachable=bool(r.reachable), length=float(r.length), cost=float(r.cost),
        node_ids=r.node_ids, start_snap=float(r.start_snap), goal_snap=float(r.goal_snap),
        refined=bool(r.refined), refine_failed=bool(r.refine_failed), message=r.message or "",
        frame_id=ros.FRAME_ID)
    rows = pose_rows(r.waypoints)
    if packed:
        resp.pose_values.extend(itertools.chain.from_iterable(rows))
    else:
        add_waypoint, add_pose = resp.waypoints.add, resp.poses.add
        for x, y, z, qx, qy, qz, qw in rows:
            add_waypoint(x=x, y=y, z=z)
            pose = add_pose()
            position, orientation = pose.position, pose.orientation
            position.x, position.y, position.z = x, y, z
            orientation.x, orientation.y, orientation.z, orientation.w = qx, qy, qz, qw
    for i in r.interactions:
        resp.interactions.add(object_id=int(i.object_id), label=i.label or "",
                              cost=float(i.cost), node_id=int(i.node_id),
                              position=point(i.position))
    return resp


def pose(p: np.ndarray) -> pb.Pose:
    """(x, y, z, qx, qy, qz, qw) -> Pose."""
    return pb.Pose(position=point(p[:3]),
                   orientation=pb.Quaternion(x=p[3], y=p[4], z=p[5], w=p[6]))


def floor_map(fmap, floor: dict) -> pb.FloorMap:
    h, w = fmap.occupancy.shape
    return pb.FloorMap(
        frame_id=ros.FRAME_ID, floor_id=int(floor["floor_id"]), level=int(floor["level"]),
        resolution=float(fmap.resolution), width=w, height=h,
        origin=pose(np.array([fmap.origin[0], fmap.origin[1], floor["z_floor"], 0, 0, 0, 1.0])),
        data=ros.occupancy_data(fmap).tobytes(),
        navigable=np.asarray(fmap.navigable, np.uint8).tobytes())


# -- jobs -----------------------------------------------------------------------------------
def stage(s: Stage) -> pb.StageProgress:
    return pb.StageProgress(stage=s.stage, fraction=s.fraction, message=s.message,
                            done=s.done, total=s.total)


JOB_STATE_NAMES = {v: k for k, v in _JOB_STATE.items()}


def job(s: JobStatus) -> pb.Job:
    return pb.Job(job_id=s.job_id, kind=_JOB_KIND[s.kind], state=_JOB_STATE[s.state],
                  scene=s.scene, version=s.version, error=s.error, error_code=s.error_code,
                  stages=[stage(x) for x in s.stages], created_at=timestamp(s.created_at),
                  started_at=timestamp(s.started_at), finished_at=timestamp(s.finished_at),
                  frames=s.frames)
