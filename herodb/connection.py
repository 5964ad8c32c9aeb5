"""`herodb.connect`: one API over an embedded database and a remote server, in the manner of
`lancedb.connect`.

    db = herodb.connect("DB")                          # a directory: embedded
    db = herodb.connect("grpc://127.0.0.1:50051")      # a server (grpcs:// for TLS)
    db.scenes(); house = db.scene("house")
    house.ground("find the bed in the bedroom").objects[0]
    house.plan_path((1, 1, 0), "the bed", refine=True).waypoints
    db.query("USE SCENE house MATCH (o:Object) RETURN o.label")    # pyarrow.Table

Both kinds return the same types (`herodb_client.types`: SceneInfo, SearchHit, GroundResult,
PathResult, DeleteResult; `pyarrow.Table` for HQL and SQL) and raise the same `herodb.errors`
classes: a remote failure is re-raised as the class the server raised.
"""
from __future__ import annotations

import json
import os
from abc import ABC, abstractmethod
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, Sequence

import numpy as np

from herodb import errors
from herodb_client import types as t

if TYPE_CHECKING:
    import pyarrow as pa

    from herodb.store import Database
    from herodb_client import Client, HeroDBClientError

Progress = Callable[[str, int, int, str], None]      # (stage, done, total, message)
Point = Any          # a node id, an (x, y, z) point, or a text grounded to its best object
REMOTE_SCHEMES = ("grpc://", "grpcs://")


def connect(target: str | os.PathLike[str], token: str | None = None, read_only: bool = False,
            *, create: bool = True, **client_options: Any) -> Connection:
    """Open a database directory (embedded) or a server ("grpc://HOST:PORT", "grpcs://" for
    TLS with the system roots or `root_certificates=`).

    token: bearer token of a server. read_only: open for reading only (several processes may
    read a directory while no writer holds it; a remote connection refuses writes itself).
    create: a missing directory becomes a new database (embedded, not read-only); with
    create=False a directory that is not a HeroDB database is refused. client_options go to
    `herodb_client.Client` (timeout, root_certificates, client_cert, client_key, ...)."""
    text = os.fspath(target)
    if text.startswith(REMOTE_SCHEMES):
        scheme, _, address = text.partition("://")
        if not address:
            raise errors.InvalidArgument(f"expected {scheme}://HOST:PORT, got {text!r}",
                                         field="target")
        if scheme == "grpcs" and not client_options.get("root_certificates"):
            client_options.setdefault("tls", True)
        return RemoteConnection(address, token=token, read_only=read_only, **client_options)
    if token is not None or client_options:
        raise errors.InvalidArgument("a token and client options are for a server "
                                     "(grpc://HOST:PORT); an embedded database takes none",
                                     field="token" if token is not None else "client_options")
    return EmbeddedConnection(text, read_only=read_only, create=create)


class Connection(ABC):
    """What both kinds of connection offer (see `connect`)."""

    read_only: bool

    # -- scenes -----------------------------------------------------------------------------
    @abstractmethod
    def scenes(self) -> list[t.SceneInfo]:
        """Every scene with its current version, versions and row counts."""

    def scene(self, name: str | None = None, version: int | None = None) -> SceneHandle:
        """The scene `name` (or the only one) at `version` (default: its current one)."""
        return SceneHandle(self, name, version)

    @abstractmethod
    def delete(self, scene: str, version: int | None = None) -> t.DeleteResult:
        """Delete a whole scene, or one version of it."""

    # -- search, grounding, paths -----------------------------------------------------------
    @abstractmethod
    def search(self, scene: str | None, text: str | None = None,
               vector: Sequence[float] | np.ndarray | None = None, *, layer: str | None = None,
               k: int = 10, floor_id: int | None = None, room_id: int | None = None,
               space: str | None = None, mode: str = "vector", version: int | None = None
               ) -> list[t.SearchHit]:
        """The k nodes nearest a text or a vector (mode vector, text or hybrid), filtered."""

    @abstractmethod
    def ground(self, scene: str | None, text: str, *, k_rooms: int = 3, k_objects: int = 5,
               space: str | None = None, version: int | None = None) -> t.GroundResult:
        """"Find the X in the Y": rooms first, then the objects inside them."""

    @abstractmethod
    def plan_path(self, scene: str | None, start: Point, goal: Point, *,
                  interactive: bool = True, refine: bool = False,
                  version: int | None = None, **options: Any) -> t.PathResult:
        """options: max_interactions, forbidden_categories, cost_scale, interaction_costs,
        robot_radius, refine_time, refine_seed."""

    # -- maps -------------------------------------------------------------------------------
    @abstractmethod
    def get_floor_map(self, scene: str | None, floor_id: int | None = None, *,
                      version: int | None = None) -> t.FloorMap:
        """A floor's occupancy grid (nav_msgs/OccupancyGrid layout; the lowest floor when
        floor_id is None)."""

    @abstractmethod
    def render_map(self, scene: str | None, *, level: int | None = None,
                   path: tuple[Sequence[float], Sequence[float]] | None = None,
                   highlight: Sequence[int] = (), version: int | None = None
                   ) -> tuple[bytes, t.PathResult | None]:
        """A top-down PNG of the scene version and the path drawn (see herodb.render)."""

    # -- query languages --------------------------------------------------------------------
    @abstractmethod
    def query(self, text: str, params: dict[str, Any] | None = None, *,
              max_rows: int | None = None, timeout: float | None = None) -> pa.Table:
        """An HQL query (docs/hql.md)."""

    @abstractmethod
    def sql(self, statement: str, *, max_rows: int | None = None,
            timeout: float | None = None) -> pa.Table:
        """One read-only SQL statement over the scene tables."""

    # -- writing ----------------------------------------------------------------------------
    @abstractmethod
    def update(self, scene: str, ops: Sequence[dict[str, Any]], *,
               expected_version: int | None = None) -> int:
        """Apply typed ops (docs: herodb.updates) as one new version; returns it. A stale
        `expected_version` raises Aborted."""

    @abstractmethod
    def report_interaction(self, scene: str, object_id: int, succeeded: bool,
                           new_centroid: Sequence[float] | None = None, *,
                           expected_version: int | None = None) -> int:
        """What happened when the robot tried to move an object; returns the new version."""

    @abstractmethod
    def watch(self, scene: str, from_version: int = 0) -> Iterator[t.SceneChange]:
        """Each committed version after `from_version` (0: from now on), then each new one
        as it commits. Embedded, it sees the writes of this process (another process cannot
        write the directory meanwhile); follow a server to see every writer's."""

    @abstractmethod
    def ingest(self, source: str | os.PathLike[str], scene: str, *, format: str | None = None,
               config: Any = None, progress: Progress | None = None) -> int:
        """Ingest a source into the next version of `scene`; returns the version. Remote, the
        path is read by the server from its own file system."""

    def _check_writable(self) -> None:
        if self.read_only:
            raise errors.PermissionDenied(f"{self} is open read-only")

    @abstractmethod
    def close(self) -> None:
        """Release the database or the channel."""

    def __enter__(self) -> Connection:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SceneHandle:
    """One scene of a connection (current version unless pinned): the connection's scene
    calls with the scene filled in."""

    def __init__(self, connection: Connection, name: str | None, version: int | None) -> None:
        self.connection, self.name, self.version = connection, name, version

    def search(self, text: str | None = None, vector: Sequence[float] | None = None,
               **options: Any) -> list[t.SearchHit]:
        return self.connection.search(self.name, text, vector, version=self.version, **options)

    def ground(self, text: str, **options: Any) -> t.GroundResult:
        return self.connection.ground(self.name, text, version=self.version, **options)

    def plan_path(self, start: Point, goal: Point, **options: Any) -> t.PathResult:
        return self.connection.plan_path(self.name, start, goal, version=self.version,
                                         **options)

    def __repr__(self) -> str:
        return f"SceneHandle({self.name!r}, version={self.version})"


class EmbeddedConnection(Connection):
    def __init__(self, path: str | Path, *, read_only: bool = False, create: bool = True
                 ) -> None:
        from herodb.dbdir import require_database
        from herodb.store import Database

        self.path, self.read_only = Path(path), read_only
        if not create:
            require_database(self.path)
        self.db: Database = Database(self.path, read_only=read_only)

    def __repr__(self) -> str:
        return f"EmbeddedConnection({str(self.path)!r})"

    def scenes(self) -> list[t.SceneInfo]:
        rows = self.db.cursor().execute(
            "SELECT scene_id, version, created_at, source, embeddings FROM store.scene_versions "
            "WHERE status = 'committed' ORDER BY scene_id, version").fetchall()
        versions: dict[int, list[t.SceneVersion]] = {}
        for sid, version, created, source, spaces in rows:
            versions.setdefault(int(sid), []).append(t.SceneVersion(
                int(version), created, source or "",
                [t.EmbeddingSpace(s["model_id"], int(s["dim"]), int(s.get("rows", 0)))
                 for s in json.loads(spaces or "[]")]))
        return [t.SceneInfo(i.name, i.scene_id, i.current_version, versions.get(i.scene_id, []),
                            i.current_version, dict(i.counts), i.created_at)
                for i in self.db.scenes()]

    def delete(self, scene: str, version: int | None = None) -> t.DeleteResult:
        self._check_writable()
        if version is None:
            self.db.delete_scene(scene)
        else:
            self.db.delete_version(scene, int(version))
        remaining = [list(i.versions) for i in self.db.scenes() if i.name == scene]
        return t.DeleteResult(not remaining, remaining[0] if remaining else [])

    def search(self, scene: str | None, text: str | None = None,
               vector: Sequence[float] | np.ndarray | None = None, *, layer: str | None = None,
               k: int = 10, floor_id: int | None = None, room_id: int | None = None,
               space: str | None = None, mode: str = "vector", version: int | None = None
               ) -> list[t.SearchHit]:
        table = self.db.scene(scene, version).search(
            text, vector, layer=layer, k=k, floor_id=floor_id, room_id=room_id, space=space,
            mode=mode)
        return [t.SearchHit(r["node_id"], r["layer"], r["floor_id"], r["room_id"], r["label"],
                            float(r["score"])) for r in table.to_pylist()]

    def ground(self, scene: str | None, text: str, *, k_rooms: int = 3, k_objects: int = 5,
               space: str | None = None, version: int | None = None) -> t.GroundResult:
        g = self.db.scene(scene, version).ground(text, k_rooms=k_rooms, k_objects=k_objects,
                                                 space=space)
        return t.GroundResult(
            g.target, g.room_phrase,
            [t.RoomHit(r.room_id, r.label, float(r.score)) for r in g.rooms],
            [t.ObjectHit(o.object_id, o.room_id, o.label, [float(c) for c in o.centroid],
                         float(o.score), float(o.object_score)) for o in g.objects])

    def plan_path(self, scene: str | None, start: Point, goal: Point, *,
                  interactive: bool = True, refine: bool = False,
                  version: int | None = None, **options: Any) -> t.PathResult:
        return _path(self.db.scene(scene, version).plan_path(
            start, goal, interactive=interactive, refine=refine, **options))

    def get_floor_map(self, scene: str | None, floor_id: int | None = None, *,
                      version: int | None = None) -> t.FloorMap:
        from herodb import ros
        sc = self.db.scene(scene, version)
        floor = ros.floor_of(sc, floor_id)
        fmap = sc.floor_map(floor["floor_id"])
        h, w = fmap.occupancy.shape
        return t.FloorMap(ros.FRAME_ID, int(floor["floor_id"]), int(floor["level"]),
                          float(fmap.resolution), w, h,
                          np.array([*fmap.origin, floor["z_floor"], 0, 0, 0, 1.0]),
                          ros.occupancy_data(fmap), fmap.navigable.astype(bool))

    def render_map(self, scene: str | None, *, level: int | None = None,
                   path: tuple[Sequence[float], Sequence[float]] | None = None,
                   highlight: Sequence[int] = (), version: int | None = None
                   ) -> tuple[bytes, t.PathResult | None]:
        from herodb.render import render_map
        png, r = render_map(self.db.scene(scene, version), level=level, path=path,
                            highlight=highlight)
        return png, None if r is None else _path(r)

    def query(self, text: str, params: dict[str, Any] | None = None, *,
              max_rows: int | None = None, timeout: float | None = None) -> pa.Table:
        return self.db.query(text, params or {}, **_limits(max_rows, timeout))

    def sql(self, statement: str, *, max_rows: int | None = None,
            timeout: float | None = None) -> pa.Table:
        return self.db.sql(statement, **_limits(max_rows, timeout))

    def update(self, scene: str, ops: Sequence[dict[str, Any]], *,
               expected_version: int | None = None) -> int:
        self._check_writable()
        return self.db.update(scene, list(ops), expected_version=expected_version)

    def report_interaction(self, scene: str, object_id: int, succeeded: bool,
                           new_centroid: Sequence[float] | None = None, *,
                           expected_version: int | None = None) -> int:
        self._check_writable()
        return self.db.report_interaction(scene, object_id, succeeded, new_centroid,
                                          expected_version=expected_version)

    def watch(self, scene: str, from_version: int = 0) -> Iterator[t.SceneChange]:
        for change in self.db.watch(scene, from_version or None):
            yield _scene_change(change)

    def ingest(self, source: str | os.PathLike[str], scene: str, *, format: str | None = None,
               config: Any = None, progress: Progress | None = None) -> int:
        self._check_writable()
        return self.db.ingest(source, scene, format=format, config=config, progress=progress)

    def close(self) -> None:
        self.db.close()


class RemoteConnection(Connection):
    def __init__(self, address: str, *, token: str | None = None, read_only: bool = False,
                 **client_options: Any) -> None:
        from herodb_client import Client

        self.address, self.read_only = address, read_only
        self.client: Client = Client(address, token=token, **client_options)

    def __repr__(self) -> str:
        return f"RemoteConnection({self.address!r})"

    def _do(self, method: str, *args: Any, **kwargs: Any) -> Any:
        from herodb_client import HeroDBClientError
        try:
            return getattr(self.client, method)(*args, **kwargs)
        except HeroDBClientError as exc:
            raise as_herodb_error(exc) from None

    def scenes(self) -> list[t.SceneInfo]:
        return self._do("list_scenes")

    def delete(self, scene: str, version: int | None = None) -> t.DeleteResult:
        self._check_writable()
        return self._do("delete_scene", scene, int(version or 0))

    def search(self, scene: str | None, text: str | None = None,
               vector: Sequence[float] | np.ndarray | None = None, *,
               version: int | None = None, **options: Any) -> list[t.SearchHit]:
        return self._do("search", scene, text, vector, version=version or 0, **options)

    def ground(self, scene: str | None, text: str, *, version: int | None = None,
               **options: Any) -> t.GroundResult:
        return self._do("ground", scene, text, version=version or 0, **options)

    def plan_path(self, scene: str | None, start: Point, goal: Point, *,
                  version: int | None = None, **options: Any) -> t.PathResult:
        return self._do("plan_path", scene, start, goal, version=version or 0, **options)

    def get_floor_map(self, scene: str | None, floor_id: int | None = None, *,
                      version: int | None = None) -> t.FloorMap:
        return self._do("get_floor_map", scene, floor_id, version=version or 0)

    def render_map(self, scene: str | None, *, version: int | None = None,
                   **options: Any) -> tuple[bytes, t.PathResult | None]:
        return self._do("render_map", scene, version=version or 0, **options)

    def query(self, text: str, params: dict[str, Any] | None = None, *,
              max_rows: int | None = None, timeout: float | None = None) -> pa.Table:
        return self._do("query", text, params, max_rows=max_rows or 0, timeout=timeout)

    def sql(self, statement: str, *, max_rows: int | None = None,
            timeout: float | None = None) -> pa.Table:
        return self._do("sql", statement, max_rows=max_rows or 0, timeout=timeout)

    def update(self, scene: str, ops: Sequence[dict[str, Any]], *,
               expected_version: int | None = None) -> int:
        self._check_writable()
        return int(self._do("update_scene", scene, list(ops),
                            expected_version=expected_version).version)

    def report_interaction(self, scene: str, object_id: int, succeeded: bool,
                           new_centroid: Sequence[float] | None = None, *,
                           expected_version: int | None = None) -> int:
        self._check_writable()
        return int(self._do("report_interaction", scene, object_id, succeeded, new_centroid,
                            expected_version=expected_version).version)

    def watch(self, scene: str, from_version: int = 0) -> Iterator[t.SceneChange]:
        """One WatchScene stream lasts the client's deadline: the next one resumes after the
        last version seen (or after the version current when the watch began), so the watch
        follows until the server ends it or the connection closes."""
        import grpc

        from herodb_client import HeroDBClientError
        after = int(from_version) or self._do("get_scene", scene).current_version
        while True:
            try:
                for change in self.client.watch_scene(scene, after, timeout=None):
                    after = change.version
                    yield change
                return                                   # the server ended it (stopping)
            except HeroDBClientError as exc:
                if exc.code != grpc.StatusCode.DEADLINE_EXCEEDED:
                    raise as_herodb_error(exc) from None

    def ingest(self, source: str | os.PathLike[str], scene: str, *, format: str | None = None,
               config: Any = None, progress: Progress | None = None) -> int:
        self._check_writable()
        if config is not None and hasattr(config, "to_dict"):   # an IngestConfig
            config = _changed(config.to_dict(), type(config)().to_dict())
        job = self._do("start_ingest", os.fspath(source), scene, format=format, config=config)

        def on_event(event: t.JobEvent) -> None:
            if progress is not None and event.progress is not None:
                p = event.progress
                progress(p.stage, p.done, p.total, p.message)

        job = self._do("wait_job", job.job_id, on_event=on_event)
        if job.state != "succeeded":
            raise _error_class(None, job.error_code or "INTERNAL")(
                f"ingest job {job.job_id} {job.state}: {job.error}")
        return int(job.version)

    def list_jobs(self, *, state: str | None = None, scene: str | None = None,
                  limit: int = 100) -> list[t.Job]:
        """The server's ingest jobs, newest first (also those of its earlier runs)."""
        return self._do("list_jobs", state=state, scene=scene, limit=limit)

    def close(self) -> None:
        self.client.close()


def _path(r: Any) -> t.PathResult:
    """The planner's PathResult as the client's, with poses along the waypoints."""
    from herodb.ros import FRAME_ID
    from planner.poses import path_poses

    waypoints = np.asarray(r.waypoints, np.float64).reshape(-1, 3)
    return t.PathResult(
        bool(r.reachable), float(r.length), float(r.cost), waypoints,
        [int(n) for n in r.node_ids],
        [t.Interaction(int(i.object_id), i.label, float(i.cost), int(i.node_id),
                       np.asarray(i.position, np.float64)) for i in r.interactions],
        float(r.start_snap), float(r.goal_snap), bool(r.refined), bool(r.refine_failed),
        r.message or "", path_poses(waypoints), FRAME_ID)


def _changed(config: dict[str, dict[str, Any]], defaults: dict[str, dict[str, Any]]
             ) -> dict[str, dict[str, Any]]:
    """The values that differ from the defaults (a server applies them to its own defaults;
    the defaults hold NaNs, which a protobuf Struct cannot carry)."""
    def same(a: Any, b: Any) -> bool:
        return a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b)

    out = {stage: {k: v for k, v in values.items()
                   if not same(v, defaults.get(stage, {}).get(k))}
           for stage, values in config.items()}
    return {stage: values for stage, values in out.items() if values}


def _scene_change(change: dict[str, Any]) -> t.SceneChange:
    return t.SceneChange(change["version"], list(change["nodes"]), list(change["ops"]),
                         change["created_at"])


def _limits(max_rows: int | None, timeout: float | None) -> dict[str, Any]:
    """The embedded calls' keyword limits; None keeps the store's defaults."""
    return {k: v for k, v in (("max_rows", max_rows), ("timeout", timeout)) if v is not None}


def _error_class(name: str | None, status: str) -> type[errors.HeroDBError]:
    cls = getattr(errors, name or "", None)
    if isinstance(cls, type) and issubclass(cls, errors.HeroDBError):
        return cls
    return next((c for c in vars(errors).values() if isinstance(c, type)
                 and issubclass(c, errors.HeroDBError) and c.grpc_status == status),
                errors.HeroDBError)


def as_herodb_error(exc: HeroDBClientError) -> errors.HeroDBError:
    """The herodb.errors class the server raised (by name), carrying the server's message."""
    cls = _error_class(exc.error_type, exc.code.name)
    out = cls.__new__(cls)
    Exception.__init__(out, exc.details)
    if isinstance(out, errors.QueryError):
        out.line, out.column, out.snippet = exc.line, exc.column, None
    return out
