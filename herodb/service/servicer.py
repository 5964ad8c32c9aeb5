"""The herodb.v1.HeroDB servicer: each RPC translates its request into a call on the embedded
store, the result into protobuf, and any error into a gRPC status (see `status_of`)."""
from __future__ import annotations

import functools
import logging
import math
import threading
import time
from collections import OrderedDict
from pathlib import Path
from typing import Any, Callable

import grpc
import pyarrow as pa
from google.protobuf import struct_pb2

from herodb.errors import (DeadlineExceeded, HeroDBError, InvalidArgument, NotFound,
                           QueryError, ResourceExhausted)
from herodb.service import convert
from herodb.service.auth import CALLER_ROLE
from herodb.service.frames import ClientFrames, decode_frame
from herodb.service.jobs import JobQueue
from herodb.service.settings import ServiceSettings, resolve_ingest_path
from herodb.sql import DEFAULT_MAX_ROWS, DEFAULT_TIMEOUT  # a query without a client deadline
from herodb.validate import check_scene_name
from herodb_client.pb import herodb_pb2 as pb
from herodb_client.pb import herodb_pb2_grpc as pb_grpc
from planner.errors import PlanDeadline, PlannerInputError

log = logging.getLogger(__name__)

MAX_DEPTH = 16
MAX_REFINE_TIME = 10.0           # seconds of OMPL refinement a PlanPath may ask for
PATH_TIMEOUT = 30.0              # seconds a PlanPath may take without a client deadline
PATH_RESPONSES = 256             # unrefined PlanPath responses kept per scene version
QUERY_RESPONSES = 256            # HQL responses kept per scene version, each of at most
QUERY_RESPONSE_BYTES = 16 << 10  # these bytes (4 MB a version)
# tables read tokens may not query: version sources (server paths), ingest params, jobs
READER_HIDDEN = frozenset({"scene_versions", "jobs"})
_LAYER_NAMES = {enum: name for name, enum in convert.LAYER_ENUM.items()}
_MODES = {pb.SEARCH_MODE_UNSPECIFIED: "vector", pb.SEARCH_MODE_VECTOR: "vector",
          pb.SEARCH_MODE_TEXT: "text", pb.SEARCH_MODE_HYBRID: "hybrid"}


# -- errors ---------------------------------------------------------------------------------
class Unimplemented(HeroDBError):
    grpc_status = "UNIMPLEMENTED"


def status_of(exc: BaseException) -> tuple[grpc.StatusCode, str]:
    if isinstance(exc, HeroDBError):
        return grpc.StatusCode[exc.grpc_status], str(exc)
    if isinstance(exc, PlannerInputError):
        return grpc.StatusCode.INVALID_ARGUMENT, str(exc)
    if isinstance(exc, PlanDeadline):
        return grpc.StatusCode.DEADLINE_EXCEEDED, str(exc)
    return grpc.StatusCode.INTERNAL, f"internal error: {type(exc).__name__}: {exc}"


def _abort(context: grpc.ServicerContext, exc: BaseException, method: str) -> None:
    code, message = status_of(exc)
    if code == grpc.StatusCode.INTERNAL:
        log.exception("%s failed", method)
    else:
        log.info("%s: %s: %s", method, code.name, message.splitlines()[0])
    trailing = [("herodb-error-type", type(exc).__name__)]
    if isinstance(exc, QueryError) and exc.line is not None:
        trailing += [("herodb-error-line", str(exc.line)),
                     ("herodb-error-column", str(exc.column))]
    context.set_trailing_metadata(tuple(trailing))
    context.abort(code, message)


def rpc(fn: Callable) -> Callable:
    """Map exceptions of a unary handler to statuses."""
    @functools.wraps(fn)
    def handler(self, request, context):
        try:
            return fn(self, request, context)
        except Exception as exc:  # noqa: BLE001 - every error becomes a status
            _abort(context, exc, fn.__name__)
    return handler


def rpc_stream(fn: Callable) -> Callable:
    """Map exceptions of a server-streaming handler to statuses."""
    @functools.wraps(fn)
    def handler(self, request, context):
        try:
            yield from fn(self, request, context)
        except Exception as exc:  # noqa: BLE001
            _abort(context, exc, fn.__name__)
    return handler


def deadline_of(context: grpc.ServicerContext) -> float | None:
    """The client's deadline as a time.monotonic() value, or None without one."""
    remaining = context.time_remaining()
    if remaining is None or remaining > 1e8:
        return None
    if remaining <= 0:
        raise DeadlineExceeded("the call's deadline passed before the work started")
    return time.monotonic() + remaining


class KeptResponses:
    """The `capacity` most recently used responses of one scene version, by request bytes
    (kept in the version's derived values, so they go when the version is deleted). A kept
    message is only ever serialized again, never changed."""

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self._responses: OrderedDict[bytes, Any] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: bytes) -> Any:
        with self._lock:
            response = self._responses.get(key)
            if response is not None:
                self._responses.move_to_end(key)
            return response

    def put(self, key: bytes, response: Any) -> Any:
        with self._lock:
            self._responses[key] = response
            while len(self._responses) > self.capacity:
                self._responses.popitem(last=False)
        return response

    def __len__(self) -> int:
        return len(self._responses)


# -- the servicer ---------------------------------------------------------------------------
class HeroDBServicer(pb_grpc.HeroDBServicer):
    def __init__(self, db, jobs: JobQueue, *, max_message_bytes: int,
                 max_ingest_bytes: int = 2 << 30, max_rows: int = DEFAULT_MAX_ROWS,
                 settings: ServiceSettings | None = None, ingest_root: Path | None = None
                 ) -> None:
        self.db, self.jobs = db, jobs
        self.settings, self.ingest_root = settings or ServiceSettings(), ingest_root
        self.max_message_bytes, self.max_ingest_bytes = max_message_bytes, max_ingest_bytes
        self.max_rows = max_rows
        self._scenes: OrderedDict[tuple[str, int], Any] = OrderedDict()
        self._current_of: tuple[dict[str, int], int] = ({}, -1)   # (name -> version, gen)
        self._catalogs: dict[bool, tuple[int, tuple[list, dict]]] = {}   # redact -> (gen, ..)
        self._lock = threading.Lock()
        self.stopping = threading.Event()      # set on shutdown: change feeds end cleanly

    # -- helpers ----------------------------------------------------------------------------
    def scene(self, ref: pb.SceneRef):
        """The Scene of `ref`, cached per (name, version) so nav graphs load once."""
        name, version = ref.name or None, ref.version or None
        if name is not None and version is None:
            version = self._current_version(name)
        key = (name, version)
        with self._lock:
            if name is not None and key in self._scenes:
                self._scenes.move_to_end(key)
                return self._scenes[key]
        scene = self.db.scene(name, version)
        with self._lock:
            self._scenes[(scene.name, scene.version)] = scene
            while len(self._scenes) > 32:
                self._scenes.popitem(last=False)
        return scene

    def _current_version(self, name: str) -> int:
        """The current version of `name`, looked up again only after this server committed
        something (it is the only writer of its database)."""
        generation = self.db.generation      # read before the lookup: a commit in between
        with self._lock:                     # leaves the entry stale-marked
            if self._current_of[1] != generation:
                self._current_of = ({}, generation)
            known = self._current_of[0].get(name)
        if known is not None:
            return known
        row = self.db.cursor().execute("SELECT current_version FROM store.scenes WHERE "
                                       "name = ?", [name]).fetchall()
        if not row:
            raise NotFound(f"no scene named {name!r}")
        with self._lock:
            if self._current_of[1] == generation:
                self._current_of[0][name] = int(row[0][0])
        return int(row[0][0])

    def _catalog(self, redact: bool) -> tuple[list, dict[int, list[pb.SceneVersion]]]:
        """`db.scenes()` and the committed versions by scene id, read again only after this
        server committed something (as `_current_version`)."""
        generation = self.db.generation
        with self._lock:
            known = self._catalogs.get(redact)
        if known is not None and known[0] == generation:
            return known[1]
        value = (self.db.scenes(), convert.versions_by_scene(self.db, redact=redact))
        with self._lock:
            self._catalogs[redact] = (generation, value)
        return value

    def forget_scenes(self) -> None:
        with self._lock:
            self._scenes.clear()

    def _arrow(self, table: pa.Table) -> pb.ArrowResult:
        sink = pa.BufferOutputStream()
        with pa.ipc.new_stream(sink, table.schema) as writer:
            writer.write_table(table)
        buf = sink.getvalue()
        if buf.size > self.max_message_bytes - 4096:
            raise ResourceExhausted(
                f"the result is {buf.size} bytes as Arrow IPC, over the server's message limit "
                f"of {self.max_message_bytes} bytes; select fewer columns or rows")
        return pb.ArrowResult(arrow_ipc=buf.to_pybytes(), num_rows=table.num_rows)

    def _limits(self, max_rows: int, context) -> tuple[int, float]:
        deadline = deadline_of(context)
        timeout = DEFAULT_TIMEOUT if deadline is None else min(
            DEFAULT_TIMEOUT, deadline - time.monotonic())
        rows = min(max_rows or self.max_rows, self.max_rows)
        return rows, max(timeout, 0.001)

    # -- scenes -----------------------------------------------------------------------------
    @rpc
    def ListScenes(self, request, context):
        infos, versions = self._catalog(redact=_reader())
        return pb.ListScenesResponse(scenes=[
            convert.scene_info(i, versions.get(i.scene_id, []), i.current_version, i.counts)
            for i in infos])

    @rpc
    def GetScene(self, request, context):
        scene = self.scene(request.scene)
        infos, versions = self._catalog(redact=_reader())
        info = next((i for i in infos if i.name == scene.name), None)
        if info is None:    # deleted since `scene` was resolved
            raise NotFound(f"no scene named {scene.name!r}")
        counts = scene.counts()
        return convert.scene_info(info, versions.get(scene.scene_id, []), scene.version, counts)

    @rpc
    def DeleteScene(self, request, context):
        name = request.scene.name
        if not name:
            raise InvalidArgument("name the scene to delete", field="scene.name")
        if request.scene.version:
            self.db.delete_version(name, int(request.scene.version))
        else:
            self.db.delete_scene(name)
        self.forget_scenes()
        remaining = [i.versions for i in self.db.scenes() if i.name == name]
        return pb.DeleteSceneResponse(scene_deleted=not remaining,
                                      remaining_versions=list(remaining[0]) if remaining else [])

    # -- nodes ------------------------------------------------------------------------------
    @rpc
    def GetNode(self, request, context):
        scene = self.scene(request.scene)
        nodes = convert.NodeIndex.of(scene).nodes([int(request.node_id)])
        if not nodes:
            raise NotFound(f"scene {scene.name!r} v{scene.version} has no node "
                           f"{request.node_id}")
        return nodes[0]

    @rpc
    def ListNodes(self, request, context):
        scene = self.scene(request.scene)
        layer = _LAYER_NAMES.get(request.layer)
        if layer is None or layer == "frame":
            raise InvalidArgument("layer must be building, floor, room, object or navnode",
                                  field="layer")
        where, args = ["layer = ?"], [layer]
        for fld in ("floor_id", "room_id"):
            if request.HasField(fld):
                where.append(f"{fld} = ?")
                args.append(int(getattr(request, fld)))
        if request.label:
            where.append("lower(label) = lower(?)")
            args.append(request.label)
        if request.kind:
            if layer != "navnode":
                raise InvalidArgument("kind filters navnodes only", field="kind")
            where.append("label = ?")
            args.append(request.kind)
        if request.HasField("movable"):
            if layer != "object":
                raise InvalidArgument("movable filters objects only", field="movable")
            where.append("node_id IN (SELECT object_id FROM store.objects WHERE scene_id = ? "
                         "AND version = ? AND movable = ?)")
            args += [scene.scene_id, scene.version, bool(request.movable)]
        size = request.page_size or 1000
        if not 1 <= size <= 10_000:
            raise InvalidArgument("page_size must be between 1 and 10000", field="page_size")
        offset = _page_offset(request.page_token)
        cond = " AND ".join(where)
        total = convert.count_nodes(scene, cond, args)
        nodes = convert.nodes(scene, cond, args, limit=size, offset=offset)
        following = offset + len(nodes)
        return pb.ListNodesResponse(nodes=nodes, total=total,
                                    next_page_token=str(following) if following < total else "")

    @rpc_stream
    def Subgraph(self, request, context):
        scene = self.scene(request.scene)
        if request.depth > MAX_DEPTH:
            raise InvalidArgument(f"depth must be at most {MAX_DEPTH}", field="depth")
        start = int(request.node_id)
        index = convert.NodeIndex.of(scene)
        if not index.nodes([start]):
            raise NotFound(f"scene {scene.name!r} v{scene.version} has no node {start}")
        hops = convert.bfs(scene, start, int(request.depth), set(request.edge_kinds),
                           int(request.max_nodes or 10_000))
        for hop, (ids, edges, truncated) in enumerate(hops):
            if not context.is_active():
                return
            yield pb.SubgraphChunk(hop=hop, nodes=index.nodes(ids), edges=edges,
                                   truncated=truncated)

    # -- search, grounding, paths -----------------------------------------------------------
    @rpc
    def Search(self, request, context):
        scene = self.scene(request.scene)
        hits = scene.search(
            request.text or None, list(request.vector) or None,
            layer=_LAYER_NAMES.get(request.layer), k=request.k or 10,
            floor_id=request.floor_id if request.HasField("floor_id") else None,
            room_id=request.room_id if request.HasField("room_id") else None,
            node_ids=list(request.node_ids) or None, space=request.space or None,
            mode=_MODES.get(request.mode, "vector"))
        return convert.search_response(hits)

    @rpc
    def Ground(self, request, context):
        scene = self.scene(request.scene)
        result = scene.ground(request.text, k_rooms=request.k_rooms or 3,
                              k_objects=request.k_objects or 5, space=request.space or None)
        return convert.ground_response(result)

    @rpc
    def PlanPath(self, request, context):
        """An unrefined path is a function of the request and the committed version, which
        never changes: a repeated request gets the response built for it the first time.
        A refined one is planned anew (OMPL samples at random within a time limit; with a
        `refine_seed` it repeats its path, unless the time limit cuts it short)."""
        scene = self.scene(request.scene)
        if request.refine:
            return self._plan_path(scene, request, context)
        kept = self.db.derived.get(scene.scene_id, scene.version, "path_responses",
                                   lambda: KeptResponses(PATH_RESPONSES))
        key = request.SerializeToString(deterministic=True)
        response = kept.get(key)
        if response is None:
            response = kept.put(key, self._plan_path(scene, request, context))
        return response

    def _plan_path(self, scene, request: pb.PlanPathRequest, context) -> pb.PlanPathResponse:
        o = request.options
        options: dict[str, Any] = {"heuristic": not o.no_heuristic}
        if o.HasField("max_interactions"):
            options["max_interactions"] = int(o.max_interactions)
        if o.forbidden_categories:
            options["forbidden_categories"] = list(o.forbidden_categories)
        if o.HasField("cost_scale"):
            options["cost_scale"] = float(o.cost_scale)
        if o.interaction_costs:
            options["interaction_costs"] = {int(k): float(v)
                                            for k, v in o.interaction_costs.items()}
        refine_time = request.refine_time or 1.0
        if not 0 < refine_time <= MAX_REFINE_TIME:
            raise InvalidArgument(f"refine_time must be in (0, {MAX_REFINE_TIME:g}] seconds",
                                  field="refine_time")
        if request.HasField("refine_seed"):
            if request.refine_seed < 0:
                raise InvalidArgument(f"must be >= 0, got {request.refine_seed}",
                                      field="refine_seed")
            options["refine_seed"] = int(request.refine_seed)
        deadline = deadline_of(context) or time.monotonic() + PATH_TIMEOUT
        result = scene.plan_path(
            convert.endpoint(request.start, "start"), convert.endpoint(request.goal, "goal"),
            interactive=request.mode != pb.PATH_MODE_STATIC, refine=request.refine,
            deadline=deadline, robot_radius=request.robot_radius or 0.2,
            refine_time=refine_time, **options)
        return convert.path_response(result, packed=request.packed_poses)

    # -- maps -------------------------------------------------------------------------------
    @rpc
    def GetFloorMap(self, request, context):
        from herodb.ros import floor_of

        scene = self.scene(request.scene)
        floor = floor_of(scene, request.floor_id if request.HasField("floor_id") else None)
        fmap = scene.floor_map(floor["floor_id"])
        if 2 * fmap.occupancy.size > self.max_message_bytes - 4096:
            raise ResourceExhausted(f"the floor map has {fmap.occupancy.size} cells, over the "
                                    "server's message limit")
        return convert.floor_map(fmap, floor)

    @rpc
    def RenderMap(self, request, context):
        from herodb.render import render_map

        scene = self.scene(request.scene)
        path = None
        if request.HasField("path_start") or request.HasField("path_goal"):
            if not (request.HasField("path_start") and request.HasField("path_goal")):
                raise InvalidArgument("a path needs both path_start and path_goal",
                                      field="path_goal")
            path = tuple((p.x, p.y, p.z) for p in (request.path_start, request.path_goal))
        png, result = render_map(scene, level=request.level if request.HasField("level")
                                 else None, path=path, highlight=list(request.highlight))
        return pb.RenderMapResponse(png=png, path=convert.path_response(result)
                                    if result is not None else None)

    # -- query languages --------------------------------------------------------------------
    @rpc
    def Query(self, request, context):
        """The rows of a read of one committed version are a function of the request and the
        version, which never changes: a repeated request gets the response built for it the
        first time (one of at most QUERY_RESPONSES per version, each under
        QUERY_RESPONSE_BYTES). A response is kept only if nothing committed while it was
        built, so the version it was resolved at is the one it was read from."""
        limits = self._limits(request.max_rows, context)
        params = _plain(request.params) if request.HasField("params") else {}
        try:
            from herodb.query import result_key
            generation = self.db.generation
            version = result_key(self.db, request.text, params)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.startswith("herodb.query"):
                raise Unimplemented("HQL is not available in this build (herodb.query is "
                                    "missing)") from None
            raise
        if version is None:
            return self._query(request.text, params, *limits)
        kept = self.db.derived.get(*version, "query_responses",
                                   lambda: KeptResponses(QUERY_RESPONSES))
        key = request.SerializeToString(deterministic=True)
        response = kept.get(key)
        if response is None:
            response = self._query(request.text, params, *limits)
            if (self.db.generation == generation
                    and response.ByteSize() <= QUERY_RESPONSE_BYTES):
                kept.put(key, response)
        return response

    def _query(self, text: str, params: dict, rows: int, timeout: float) -> pb.ArrowResult:
        return self._arrow(self.db.query(text, params, max_rows=rows, timeout=timeout))

    @rpc
    def Sql(self, request, context):
        rows, timeout = self._limits(request.max_rows, context)
        params = [_plain(v) for v in request.params]
        return self._arrow(self.db.sql(request.statement, max_rows=rows, timeout=timeout,
                                       params=params or None,
                                       hidden=READER_HIDDEN if _reader() else frozenset()))

    # -- ingest jobs ------------------------------------------------------------------------
    @rpc
    def StartIngest(self, request, context):
        from ingest.sources import open_source
        scene = _scene_name(request.scene, "scene")
        if not request.path:
            raise InvalidArgument("give the server-side path of the source", field="path")
        config = self._config(request.config if request.HasField("config") else None)
        source = open_source(resolve_ingest_path(self.ingest_root, request.path),
                             format=request.format or None)
        status = self.jobs.submit("path", scene, self._ingest(source, scene, config),
                                  frames=_length(source))
        return convert.job(status)

    @rpc
    def IngestFrames(self, request_iterator, context):
        first = next(request_iterator, None)
        if first is None or first.WhichOneof("body") != "start":
            raise InvalidArgument("the first message must be a start (scene and options)",
                                  field="start")
        scene = _scene_name(first.start.scene, "start.scene")
        config = self._config(first.start.config if first.start.HasField("config") else None)
        frames, size = [], 0
        for i, msg in enumerate(request_iterator):
            if msg.WhichOneof("body") != "frame":
                raise InvalidArgument(f"message {i + 1}: only the first message may be a start",
                                      field="frame")
            frame = decode_frame(msg.frame, len(frames))
            size += frame.color.nbytes + frame.depth.nbytes
            if size > self.max_ingest_bytes:
                raise ResourceExhausted(f"the streamed frames exceed {self.max_ingest_bytes} "
                                        f"bytes decoded (at frame {len(frames)}); send fewer "
                                        "or smaller frames")
            frames.append(frame)
        source = ClientFrames(frames, first.start.source or "client-frames")
        status = self.jobs.submit("frames", scene, self._ingest(source, scene, config),
                                  frames=len(frames))
        return convert.job(status)

    def _config(self, struct: struct_pb2.Struct | None):
        """The operator's ingest config with the client's (checked) choices."""
        return self.settings.ingest_config(
            _plain(struct, "config") if struct is not None else None)

    def _ingest(self, source, scene: str, config):
        def work(progress) -> int:
            version = self.db.ingest(source, scene, config=config, progress=progress)
            self.forget_scenes()
            return version
        return work

    @rpc_stream
    def WatchJob(self, request, context):
        for event in self.jobs.watch(request.job_id, active=context.is_active):
            yield pb.JobEvent(job=convert.job(event.job),
                              progress=convert.stage(event.stage) if event.stage else None)

    @rpc
    def GetJob(self, request, context):
        return convert.job(self.jobs.get(request.job_id))

    @rpc
    def CancelJob(self, request, context):
        return convert.job(self.jobs.cancel(request.job_id))

    @rpc
    def ListJobs(self, request, context):
        state = convert.JOB_STATE_NAMES.get(request.state) if request.state else None
        if request.state and state is None:
            raise InvalidArgument("unknown job state", field="state")
        limit = request.limit or 100
        if not 1 <= limit <= 1000:
            raise InvalidArgument("limit must be between 1 and 1000", field="limit")
        return pb.ListJobsResponse(jobs=[convert.job(s) for s in self.jobs.list(
            state, request.scene or None, limit)])


    # -- updates ----------------------------------------------------------------------------
    @rpc
    def UpdateScene(self, request, context):
        scene = _scene_name(request.scene, "scene")
        ops = [_plain(op, "ops") for op in request.ops]
        expected = request.expected_version if request.HasField("expected_version") else None
        return self._committed(scene, self.db.update(scene, ops, expected_version=expected))

    @rpc
    def ReportInteraction(self, request, context):
        scene = _scene_name(request.scene, "scene")
        expected = request.expected_version if request.HasField("expected_version") else None
        version = self.db.scene(scene).report_interaction(
            int(request.object_id), bool(request.succeeded), list(request.new_centroid) or None,
            expected_version=expected)
        return self._committed(scene, version)

    def _committed(self, scene: str, version: int) -> pb.UpdateSceneResponse:
        [change] = self.db.changes(scene, version - 1, limit=1)
        return pb.UpdateSceneResponse(version=version, changed_node_ids=change["nodes"],
                                      ops=change["ops"])

    @rpc_stream
    def WatchScene(self, request, context):
        scene = _scene_name(request.scene, "scene")
        start = request.from_version or None
        for change in self.db.watch(scene, start, stop=self.stopping,
                                    active=context.is_active):
            yield pb.SceneChange(version=change["version"], changed_node_ids=change["nodes"],
                                 ops=change["ops"], created_at=convert.timestamp(
                                     change["created_at"]))


def _scene_name(name: str, field: str) -> str:
    if not name.strip():
        raise InvalidArgument("name the scene to ingest into", field=field)
    return check_scene_name(name, field)


def _reader() -> bool:
    """Whether the caller holds a read token (sees no server paths or ingest configs)."""
    return CALLER_ROLE.get() == "read"


def _page_offset(token: str) -> int:
    """The offset a ListNodes page token stands for (tokens are decimal offsets)."""
    if not token:
        return 0
    if not token.isascii() or not token.isdigit() or len(token) > 15:
        raise InvalidArgument("page_token is not one this server issued", field="page_token")
    return int(token)


def _plain(msg: struct_pb2.Struct | struct_pb2.Value | struct_pb2.ListValue,
           field: str = "params") -> Any:
    """A protobuf Struct, Value or ListValue as plain Python (what json_format.MessageToDict
    gives, read directly). Values carry every number as a double: whole numbers become ints
    again (a VERSION, a LIMIT or an id must be an integer)."""
    if isinstance(msg, struct_pb2.Struct):
        return {k: _plain(v, field) for k, v in msg.fields.items()}
    if isinstance(msg, struct_pb2.ListValue):
        return [_plain(v, field) for v in msg.values]
    kind = msg.WhichOneof("kind")
    if kind == "number_value":
        value = msg.number_value
        if not math.isfinite(value):
            raise InvalidArgument(f"numbers must be finite, got {value}", field=field)
        return int(value) if value.is_integer() and abs(value) < 2**53 else value
    if kind == "struct_value":
        return _plain(msg.struct_value, field)
    if kind == "list_value":
        return _plain(msg.list_value, field)
    return None if kind in (None, "null_value") else getattr(msg, kind)


def _length(source) -> int:
    try:
        return len(source)
    except (TypeError, HeroDBError):
        return 0
