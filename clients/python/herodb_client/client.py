"""`Client`: the HeroDB gRPC API as typed Python calls.

Every call has a deadline (`timeout`, default `Client.timeout` seconds); UNAVAILABLE (the
server restarting, a dropped connection) is retried with exponential backoff and jitter,
nothing else is. Errors raise `HeroDBClientError` with the status code, the server's message
and, for a bad query, the line and column."""
from __future__ import annotations

import random
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Iterator, Sequence

import grpc
import numpy as np
from google.protobuf import json_format, struct_pb2

from herodb_client import convert
from herodb_client import types as t
from herodb_client.frames import frame_message
from herodb_client.pb import herodb_pb2 as pb
from herodb_client.pb import herodb_pb2_grpc as pb_grpc

if TYPE_CHECKING:
    import pyarrow as pa

_LAYERS = {None: pb.LAYER_UNSPECIFIED, "building": pb.LAYER_BUILDING, "floor": pb.LAYER_FLOOR,
           "room": pb.LAYER_ROOM, "object": pb.LAYER_OBJECT, "navnode": pb.LAYER_NAVNODE,
           "frame": pb.LAYER_FRAME}
_MODES = {"vector": pb.SEARCH_MODE_VECTOR, "text": pb.SEARCH_MODE_TEXT,
          "hybrid": pb.SEARCH_MODE_HYBRID}


class HeroDBClientError(Exception):
    """A call that failed; `code` is the grpc.StatusCode, `error_type` the server's exception
    class name (e.g. "NotFound", "QueryError") when it sent one."""

    def __init__(self, code: grpc.StatusCode, details: str, *, error_type: str | None = None,
                 line: int | None = None, column: int | None = None) -> None:
        super().__init__(f"{code.name}: {details}")
        self.code, self.details, self.error_type = code, details, error_type
        self.line, self.column = line, column

    @classmethod
    def from_rpc(cls, exc: grpc.RpcError) -> "HeroDBClientError":
        meta = dict(exc.trailing_metadata() or ()) if hasattr(exc, "trailing_metadata") else {}
        line, column = meta.get("herodb-error-line"), meta.get("herodb-error-column")
        return cls(exc.code(), exc.details() or "", error_type=meta.get("herodb-error-type"),
                   line=int(line) if line else None, column=int(column) if column else None)


def _read(value: bytes | str | Path | None) -> bytes | None:
    if value is None or isinstance(value, bytes):
        return value
    return Path(value).read_bytes()


class Client:
    """A connection to a HeroDB server.

    target: "host:port". token: bearer token. root_certificates: PEM (bytes or a path) of
    the CA that signed the server's certificate (turns TLS on; `tls=True` uses the system
    roots); client_cert/client_key: PEM for mTLS; server_name overrides the name checked in
    the server certificate."""

    def __init__(self, target: str, *, token: str | None = None, tls: bool = False,
                 root_certificates: bytes | str | Path | None = None,
                 client_cert: bytes | str | Path | None = None,
                 client_key: bytes | str | Path | None = None, server_name: str | None = None,
                 timeout: float = 30.0, retries: int = 4, backoff: float = 0.1,
                 max_backoff: float = 2.0, max_message_bytes: int = 64 << 20) -> None:
        self.target, self.timeout = target, float(timeout)
        self.retries, self.backoff, self.max_backoff = int(retries), backoff, max_backoff
        options: list[tuple[str, int | str]] = [
            ("grpc.max_receive_message_length", max_message_bytes),
            ("grpc.max_send_message_length", max_message_bytes)]
        if server_name:
            options.append(("grpc.ssl_target_name_override", server_name))
        if tls or root_certificates is not None or client_cert is not None:
            creds = grpc.ssl_channel_credentials(_read(root_certificates), _read(client_key),
                                                 _read(client_cert))
            self._channel = grpc.secure_channel(target, creds, options=options)
        else:
            self._channel = grpc.insecure_channel(target, options=options)
        self._metadata = (("authorization", f"Bearer {token}"),) if token else ()
        self._stub = pb_grpc.HeroDBStub(self._channel)

    def close(self) -> None:
        self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- plumbing ---------------------------------------------------------------------------
    def _call(self, method: str, request: Any, timeout: float | None = None) -> Any:
        fn = getattr(self._stub, method)
        budget = self.timeout if timeout is None else float(timeout)
        end = time.monotonic() + budget
        for attempt in range(self.retries + 1):
            try:
                return fn(request, timeout=max(end - time.monotonic(), 0.001),
                          metadata=self._metadata)
            except grpc.RpcError as exc:
                if exc.code() != grpc.StatusCode.UNAVAILABLE or attempt == self.retries:
                    raise HeroDBClientError.from_rpc(exc) from None
                pause = min(self.max_backoff, self.backoff * 2 ** attempt)
                pause *= random.uniform(0.5, 1.0)
                if time.monotonic() + pause >= end:
                    raise HeroDBClientError.from_rpc(exc) from None
                time.sleep(pause)
        raise AssertionError("unreachable")

    def _stream(self, method: str, request: Any, timeout: float | None) -> Iterator[Any]:
        """A server stream; UNAVAILABLE before the first message is retried."""
        budget = self.timeout if timeout is None else float(timeout)
        end = time.monotonic() + budget
        for attempt in range(self.retries + 1):
            received = False
            try:
                for msg in getattr(self._stub, method)(
                        request, timeout=max(end - time.monotonic(), 0.001),
                        metadata=self._metadata):
                    received = True
                    yield msg
                return
            except grpc.RpcError as exc:
                if (exc.code() != grpc.StatusCode.UNAVAILABLE or received
                        or attempt == self.retries):
                    raise HeroDBClientError.from_rpc(exc) from None
                time.sleep(min(self.max_backoff, self.backoff * 2 ** attempt)
                           * random.uniform(0.5, 1.0))

    @staticmethod
    def _ref(scene: str | None, version: int = 0) -> pb.SceneRef:
        return pb.SceneRef(name=scene or "", version=int(version or 0))

    def health(self, service: str = "", timeout: float | None = None) -> str:
        """The server's health status name (SERVING, NOT_SERVING, ...)."""
        try:
            from grpc_health.v1 import health_pb2, health_pb2_grpc
        except ImportError:
            raise ImportError("Client.health() needs grpcio-health-checking: "
                              "pip install 'herodb-client[health]'") from None
        stub = health_pb2_grpc.HealthStub(self._channel)
        try:
            r = stub.Check(health_pb2.HealthCheckRequest(service=service),
                           timeout=self.timeout if timeout is None else timeout)
        except grpc.RpcError as exc:
            raise HeroDBClientError.from_rpc(exc) from None
        return health_pb2.HealthCheckResponse.ServingStatus.Name(r.status)

    # -- scenes -----------------------------------------------------------------------------
    def list_scenes(self, *, timeout: float | None = None) -> list[t.SceneInfo]:
        r = self._call("ListScenes", pb.ListScenesRequest(), timeout)
        return [convert.scene_info(s) for s in r.scenes]

    def get_scene(self, scene: str, version: int = 0, *, timeout: float | None = None
                  ) -> t.SceneInfo:
        return convert.scene_info(self._call("GetScene", pb.GetSceneRequest(
            scene=self._ref(scene, version)), timeout))

    def delete_scene(self, scene: str, version: int = 0, *, timeout: float | None = None
                     ) -> t.DeleteResult:
        """Delete the whole scene (version 0) or one version."""
        r = self._call("DeleteScene", pb.DeleteSceneRequest(scene=self._ref(scene, version)),
                       timeout)
        return t.DeleteResult(r.scene_deleted, list(r.remaining_versions))

    # -- nodes ------------------------------------------------------------------------------
    def get_node(self, scene: str, node_id: int, *, version: int = 0,
                 timeout: float | None = None) -> t.Node:
        return convert.node(self._call("GetNode", pb.GetNodeRequest(
            scene=self._ref(scene, version), node_id=int(node_id)), timeout))

    def list_nodes(self, scene: str, layer: str, *, floor_id: int | None = None,
                   room_id: int | None = None, label: str = "", movable: bool | None = None,
                   kind: str = "", version: int = 0, page_size: int = 1000,
                   timeout: float | None = None) -> list[t.Node]:
        """Every node of `layer` matching the filters (all pages)."""
        req = pb.ListNodesRequest(scene=self._ref(scene, version), layer=_layer(layer),
                                  label=label, kind=kind, page_size=page_size)
        if floor_id is not None:
            req.floor_id = int(floor_id)
        if room_id is not None:
            req.room_id = int(room_id)
        if movable is not None:
            req.movable = bool(movable)
        out: list[t.Node] = []
        while True:
            r = self._call("ListNodes", req, timeout)
            out += [convert.node(n) for n in r.nodes]
            if not r.next_page_token:
                return out
            req.page_token = r.next_page_token

    def subgraph(self, scene: str, node_id: int, depth: int = 1, *,
                 edge_kinds: Sequence[str] = (), max_nodes: int = 0, version: int = 0,
                 timeout: float | None = None) -> Iterator[t.SubgraphChunk]:
        req = pb.SubgraphRequest(scene=self._ref(scene, version), node_id=int(node_id),
                                 depth=int(depth), edge_kinds=list(edge_kinds),
                                 max_nodes=int(max_nodes))
        for c in self._stream("Subgraph", req, timeout):
            yield t.SubgraphChunk(c.hop, [convert.node(n) for n in c.nodes],
                                  [convert.edge(e) for e in c.edges], c.truncated)

    # -- search, grounding, paths -----------------------------------------------------------
    def search(self, scene: str | None, text: str | None = None,
               vector: Sequence[float] | np.ndarray | None = None, *, layer: str | None = None,
               k: int = 10, floor_id: int | None = None, room_id: int | None = None,
               node_ids: Sequence[int] | None = None, space: str | None = None,
               mode: str = "vector", version: int = 0, timeout: float | None = None
               ) -> list[t.SearchHit]:
        if mode not in _MODES:
            raise ValueError(f"mode must be one of {', '.join(_MODES)}")
        req = pb.SearchRequest(
            scene=self._ref(scene, version), text=text or "",
            vector=[] if vector is None else np.asarray(vector, np.float32).reshape(-1).tolist(),
            layer=_layer(layer), k=int(k), node_ids=[int(i) for i in node_ids or ()],
            space=space or "", mode=_MODES[mode])
        if floor_id is not None:
            req.floor_id = int(floor_id)
        if room_id is not None:
            req.room_id = int(room_id)
        return [convert.search_hit(h) for h in self._call("Search", req, timeout).hits]

    def ground(self, scene: str | None, text: str, *, k_rooms: int = 3, k_objects: int = 5,
               space: str | None = None, version: int = 0, timeout: float | None = None
               ) -> t.GroundResult:
        return convert.ground(self._call("Ground", pb.GroundRequest(
            scene=self._ref(scene, version), text=text, k_rooms=k_rooms, k_objects=k_objects,
            space=space or ""), timeout))

    def plan_path(self, scene: str | None, start: Any, goal: Any, *, interactive: bool = True,
                  refine: bool = False, max_interactions: int | None = None,
                  forbidden_categories: Sequence[str] = (), cost_scale: float | None = None,
                  interaction_costs: dict[int, float] | None = None, heuristic: bool = True,
                  robot_radius: float = 0.2, refine_time: float = 1.0,
                  refine_seed: int | None = None, version: int = 0,
                  timeout: float | None = None) -> t.PathResult:
        """start/goal: a node id (int), an (x, y, z) point, or a text to ground. With `refine`,
        `refine_seed` (an int >= 0) makes the refinement repeatable: the same version,
        request and seed give the same path."""
        req = pb.PlanPathRequest(
            scene=self._ref(scene, version),
            mode=pb.PATH_MODE_INTERACTIVE if interactive else pb.PATH_MODE_STATIC,
            refine=refine, robot_radius=robot_radius, refine_time=refine_time,
            packed_poses=True)
        # endpoints filled in place (a message passed to a constructor is copied)
        _set_endpoint(req.start, start)
        _set_endpoint(req.goal, goal)
        opts = req.options          # only what differs from the defaults
        opts.no_heuristic = not heuristic
        if forbidden_categories:
            opts.forbidden_categories.extend(forbidden_categories)
        if interaction_costs:
            opts.interaction_costs.update({int(k): float(v) for k, v in
                                           interaction_costs.items()})
        if max_interactions is not None:
            opts.max_interactions = int(max_interactions)
        if cost_scale is not None:
            opts.cost_scale = float(cost_scale)
        if refine_seed is not None:
            req.refine_seed = int(refine_seed)
        return convert.path(self._call("PlanPath", req, timeout))

    # -- maps -------------------------------------------------------------------------------
    def get_floor_map(self, scene: str | None, floor_id: int | None = None, *,
                      version: int = 0, timeout: float | None = None) -> t.FloorMap:
        """A floor's occupancy grid (the lowest floor when floor_id is None); see
        `herodb_client.ros.occupancy_grid` for the nav_msgs/OccupancyGrid dict."""
        req = pb.GetFloorMapRequest(scene=self._ref(scene, version))
        if floor_id is not None:
            req.floor_id = int(floor_id)
        return convert.floor_map(self._call("GetFloorMap", req, timeout))

    def render_map(self, scene: str | None, *, level: int | None = None,
                   path: tuple[Sequence[float], Sequence[float]] | None = None,
                   highlight: Sequence[int] = (), version: int = 0,
                   timeout: float | None = None) -> tuple[bytes, t.PathResult | None]:
        """A top-down PNG drawn by the server, and the path it drew (start, goal points)."""
        req = pb.RenderMapRequest(scene=self._ref(scene, version),
                                  highlight=[int(i) for i in highlight])
        if level is not None:
            req.level = int(level)
        if path is not None:
            for msg, p in zip((req.path_start, req.path_goal), path):
                msg.x, msg.y, msg.z = (float(v) for v in p)
        r = self._call("RenderMap", req, timeout)
        return r.png, convert.path(r.path) if r.HasField("path") else None

    # -- query languages --------------------------------------------------------------------
    def query(self, text: str, params: dict[str, Any] | None = None, *, max_rows: int = 0,
              timeout: float | None = None) -> pa.Table:
        req = pb.QueryRequest(text=text, max_rows=max_rows)
        if params:
            req.params.update(params)
        return _table(self._call("Query", req, timeout))

    def sql(self, statement: str, params: Sequence[Any] | None = None, *, max_rows: int = 0,
            timeout: float | None = None) -> pa.Table:
        values = [json_format.ParseDict(p, struct_pb2.Value()) for p in params or ()]
        return _table(self._call("Sql", pb.SqlRequest(statement=statement, params=values,
                                                      max_rows=max_rows), timeout))

    # -- ingest jobs ------------------------------------------------------------------------
    def start_ingest(self, path: str, scene: str, *, format: str | None = None,
                     config: dict | None = None, timeout: float | None = None) -> t.Job:
        req = pb.StartIngestRequest(path=str(path), scene=scene, format=format or "")
        if config:
            req.config.update(config)
        return convert.job(self._call("StartIngest", req, timeout))

    def ingest_frames(self, scene: str, frames: Iterable[pb.FrameData | Any], *,
                      config: dict | None = None, source: str = "",
                      timeout: float | None = None) -> t.Job:
        """Stream frames (FrameData messages, or objects with color, depth, intrinsics, pose
        such as `ingest.sources.Frame`) and queue their ingest. Not retried: the stream is
        consumed once."""
        start = pb.IngestFramesStart(scene=scene, source=source)
        if config:
            start.config.update(config)

        def messages() -> Iterator[pb.IngestFramesRequest]:
            yield pb.IngestFramesRequest(start=start)
            for f in frames:
                msg = f if isinstance(f, pb.FrameData) else frame_message(
                    f.color, f.depth, f.intrinsics, f.pose, timestamp=f.timestamp or 0.0,
                    name=getattr(f, "name", ""))
                yield pb.IngestFramesRequest(frame=msg)

        try:
            r = self._stub.IngestFrames(messages(), timeout=self.timeout if timeout is None
                                        else timeout, metadata=self._metadata)
        except grpc.RpcError as exc:
            raise HeroDBClientError.from_rpc(exc) from None
        return convert.job(r)

    def watch_job(self, job_id: str, *, timeout: float | None = 3600.0
                  ) -> Iterator[t.JobEvent]:
        for e in self._stream("WatchJob", pb.WatchJobRequest(job_id=job_id), timeout):
            yield t.JobEvent(convert.job(e.job),
                             convert.stage(e.progress) if e.HasField("progress") else None)

    def wait_job(self, job_id: str, *, timeout: float | None = 3600.0,
                 on_event: Callable[[t.JobEvent], None] | None = None) -> t.Job:
        """Follow a job to its end; returns its final state."""
        last = None
        for event in self.watch_job(job_id, timeout=timeout):
            last = event.job
            if on_event is not None:
                on_event(event)
        return last if last is not None and last.done else self.get_job(job_id)

    def get_job(self, job_id: str, *, timeout: float | None = None) -> t.Job:
        return convert.job(self._call("GetJob", pb.GetJobRequest(job_id=job_id), timeout))

    def cancel_job(self, job_id: str, *, timeout: float | None = None) -> t.Job:
        return convert.job(self._call("CancelJob", pb.CancelJobRequest(job_id=job_id),
                                      timeout))

    def list_jobs(self, *, state: str | None = None, scene: str | None = None,
                  limit: int = 100, timeout: float | None = None) -> list[t.Job]:
        """Jobs of the server's database, newest first (earlier server runs included)."""
        req = pb.ListJobsRequest(scene=scene or "", limit=limit)
        if state:
            req.state = pb.JobState.Value(f"JOB_STATE_{state.upper()}")
        return [convert.job(j) for j in self._call("ListJobs", req, timeout).jobs]

    # -- updates --------------------------------------------------------------------------
    def update_scene(self, scene: str, ops: Sequence[dict], *,
                     expected_version: int | None = None,
                     timeout: float | None = None) -> t.SceneChange:
        """Apply typed ops as one new version (needs a write token); a stale
        `expected_version` raises HeroDBClientError with code ABORTED."""
        request = pb.UpdateSceneRequest(
            scene=scene, ops=[json_format.ParseDict(op, struct_pb2.Struct()) for op in ops],
            expected_version=expected_version)
        return _change(self._call("UpdateScene", request, timeout))

    def report_interaction(self, scene: str, object_id: int, succeeded: bool,
                           new_centroid: Sequence[float] | None = None, *,
                           expected_version: int | None = None,
                           timeout: float | None = None) -> t.SceneChange:
        request = pb.ReportInteractionRequest(
            scene=scene, object_id=int(object_id), succeeded=bool(succeeded),
            new_centroid=[float(x) for x in new_centroid or ()],
            expected_version=expected_version)
        return _change(self._call("ReportInteraction", request, timeout))

    def watch_scene(self, scene: str, from_version: int = 0, *,
                    timeout: float | None = 3600.0) -> Iterator[t.SceneChange]:
        """Every committed version after `from_version` (0: from now on), in order, as
        they commit; resume after a disconnect with the last version seen."""
        request = pb.WatchSceneRequest(scene=scene, from_version=int(from_version))
        for msg in self._stream("WatchScene", request, timeout):
            yield _change(msg)


def _change(msg: pb.UpdateSceneResponse | pb.SceneChange) -> t.SceneChange:
    has_time = "created_at" in msg.DESCRIPTOR.fields_by_name and msg.HasField("created_at")
    created = msg.created_at.ToDatetime() if has_time else None
    return t.SceneChange(int(msg.version), [int(n) for n in msg.changed_node_ids],
                         list(msg.ops), created)



def _layer(name: str | None) -> pb.Layer:
    if name not in _LAYERS:
        raise ValueError(f"unknown layer {name!r}; layers: "
                         f"{', '.join(k for k in _LAYERS if k)}")
    return _LAYERS[name]


def _set_endpoint(msg: pb.Endpoint, value: Any) -> None:
    if isinstance(value, str):
        msg.text = value
    elif isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        msg.node_id = int(value)
    else:
        convert.set_point(msg.point, value)


def _table(r: pb.ArrowResult) -> pa.Table:
    try:
        import pyarrow as pa
    except ImportError:
        raise ImportError("query and SQL results are Arrow tables: pip install "
                          "'herodb-client[arrow]'") from None
    return pa.ipc.open_stream(r.arrow_ipc).read_all()
