"""One interface over an embedded database and a remote server, so the CLI's search, ground,
path, query and sql commands give the same output either way.

Both backends return the client's dataclasses (`herodb_client.types`) for search, grounding
and paths and `pyarrow.Table`s for queries; a remote error is re-raised as the same
`herodb.errors` class the embedded call would raise."""
from __future__ import annotations

from typing import Any, Iterator, Protocol, Sequence

import numpy as np
import pyarrow as pa

from herodb import errors
from herodb_client import types as t


class Backend(Protocol):
    def search(self, scene: str | None, text: str | None = None,
               vector: Sequence[float] | None = None, **options) -> list[t.SearchHit]: ...

    def ground(self, scene: str | None, text: str, **options) -> t.GroundResult: ...

    def plan_path(self, scene: str | None, start: Any, goal: Any, **options) -> t.PathResult: ...

    def query(self, text: str, params: dict | None = None, **options) -> pa.Table: ...

    def sql(self, statement: str, **options) -> pa.Table: ...

    def close(self) -> None: ...


class EmbeddedBackend:
    def __init__(self, path: str) -> None:
        import herodb
        self.db = herodb.open(path)

    def search(self, scene, text=None, vector=None, *, layer=None, k=10, floor_id=None,
               room_id=None, space=None, mode="vector") -> list[t.SearchHit]:
        table = self.db.scene(scene).search(text, vector, layer=layer, k=k, floor_id=floor_id,
                                            room_id=room_id, space=space, mode=mode)
        return [t.SearchHit(r["node_id"], r["layer"], r["floor_id"], r["room_id"], r["label"],
                            float(r["score"])) for r in table.to_pylist()]

    def ground(self, scene, text, *, k_rooms=3, k_objects=5, space=None) -> t.GroundResult:
        g = self.db.scene(scene).ground(text, k_rooms=k_rooms, k_objects=k_objects, space=space)
        return t.GroundResult(
            g.target, g.room_phrase, [t.RoomHit(r.room_id, r.label, float(r.score))
                                      for r in g.rooms],
            [t.ObjectHit(o.object_id, o.room_id, o.label, [float(c) for c in o.centroid],
                         float(o.score), float(o.object_score)) for o in g.objects])

    def plan_path(self, scene, start, goal, **options) -> t.PathResult:
        r = self.db.scene(scene).plan_path(start, goal, **options)
        return t.PathResult(
            bool(r.reachable), float(r.length), float(r.cost),
            np.asarray(r.waypoints, np.float64).reshape(-1, 3), [int(n) for n in r.node_ids],
            [t.Interaction(int(i.object_id), i.label, float(i.cost), int(i.node_id),
                           np.asarray(i.position, np.float64)) for i in r.interactions],
            float(r.start_snap), float(r.goal_snap), bool(r.refined), bool(r.refine_failed),
            r.message or "")

    def query(self, text, params=None, **options) -> pa.Table:
        return self.db.query(text, params or {}, **options)

    def sql(self, statement, **options) -> pa.Table:
        return self.db.sql(statement, **options)

    def update(self, scene, ops, expected_version=None) -> t.SceneChange:
        version = self.db.update(scene, ops, expected_version=expected_version)
        [change] = self.db.changes(scene, version - 1, limit=1)
        return _change(change)

    def watch(self, scene, from_version=0) -> Iterator[t.SceneChange]:
        for change in self.db.watch(scene, from_version or None):
            yield _change(change)

    def close(self) -> None:
        self.db.close()


class RemoteBackend:
    def __init__(self, target: str, **client_options) -> None:
        from herodb_client import Client
        self.client = Client(target, **client_options)

    def _do(self, method: str, *args, **kwargs):
        from herodb_client import HeroDBClientError
        try:
            return getattr(self.client, method)(*args, **kwargs)
        except HeroDBClientError as exc:
            raise _as_herodb_error(exc) from None

    def search(self, scene, text=None, vector=None, **options) -> list[t.SearchHit]:
        return self._do("search", scene, text, vector, **options)

    def ground(self, scene, text, **options) -> t.GroundResult:
        return self._do("ground", scene, text, **options)

    def plan_path(self, scene, start, goal, **options) -> t.PathResult:
        return self._do("plan_path", scene, start, goal, **options)

    def query(self, text, params=None, *, max_rows=0, timeout=None) -> pa.Table:
        return self._do("query", text, params, max_rows=max_rows, timeout=timeout)

    def sql(self, statement, *, max_rows=0, timeout=None) -> pa.Table:
        return self._do("sql", statement, max_rows=max_rows, timeout=timeout)

    def update(self, scene, ops, expected_version=None) -> t.SceneChange:
        return self._do("update_scene", scene, ops, expected_version=expected_version)

    def watch(self, scene, from_version=0) -> Iterator[t.SceneChange]:
        from herodb_client import HeroDBClientError
        try:
            yield from self.client.watch_scene(scene, from_version, timeout=None)
        except HeroDBClientError as exc:
            raise _as_herodb_error(exc) from None

    def close(self) -> None:
        self.client.close()


def _change(change: dict) -> t.SceneChange:
    return t.SceneChange(change["version"], list(change["nodes"]), list(change["ops"]),
                         change["created_at"])


def _as_herodb_error(exc) -> errors.HeroDBError:
    """The herodb.errors class the server raised (by name), carrying the server's message."""
    cls = getattr(errors, exc.error_type or "", None)
    if not (isinstance(cls, type) and issubclass(cls, errors.HeroDBError)):
        cls = next((c for c in vars(errors).values() if isinstance(c, type)
                    and issubclass(c, errors.HeroDBError)
                    and c.grpc_status == exc.code.name), errors.HeroDBError)
    out = cls.__new__(cls)
    Exception.__init__(out, exc.details)
    if isinstance(out, errors.QueryError):
        out.line, out.column, out.snippet = exc.line, exc.column, None
    return out
