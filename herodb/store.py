"""The embedded database: one directory with `herodb.duckdb` and `vectors/` (LanceDB).

Invariants:
- a scene version is written in one DuckDB transaction that also moves
  `scenes.current_version`, so readers see all of it or none of it;
- vector rows are written before that commit and are only ever read for committed versions;
  rows of a write that never committed are purged when the store is next opened;
- one writer at a time (a lock); readers use their own cursors and are never blocked.
"""
from __future__ import annotations

import json
import logging
import threading
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import duckdb
import numpy as np
import pyarrow as pa

from herodb import sql as sqlguard
from herodb.dbdir import DB_FILE, locked_error, require_database
from herodb.errors import InvalidArgument, NotFound, PermissionDenied, ValidationError
from herodb.model import SceneGraph
from herodb.schema import TABLES, ensure_schema
from herodb.validate import check_scene_name, node_layers, validate, validate_embeddings

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SceneInfo:
    scene_id: int
    name: str
    current_version: int
    versions: tuple[int, ...]
    created_at: datetime
    counts: dict[str, int]            # rows per layer table in the current version


def _connect(path: Path, read_only: bool = False) -> duckdb.DuckDBPyConnection:
    # No file or network access from inside the engine, for anyone: HeroDB moves data in and
    # out through Arrow, so this costs nothing and makes user SQL unable to escape.
    try:
        return duckdb.connect(str(path), read_only=read_only, config={
            "enable_external_access": False, "autoinstall_known_extensions": False,
            "autoload_known_extensions": False, "lock_configuration": True,
            "allowed_configs": sqlguard.CURSOR_SETTINGS})
    except duckdb.IOException as exc:
        if "lock" not in str(exc).lower():
            raise
        raise locked_error(path.parent, str(exc)) from None
    except duckdb.ConnectionException as exc:
        # this process already holds the file read-write (an in-process server, say): share
        # that instance; the Database refuses writes itself
        if not read_only or "different configuration" not in str(exc):
            raise
        return _connect(path)


class Database:
    """A database directory, opened for reading and writing (one process at a time) or, with
    read_only=True, for reading only (any number of processes while no writer holds it)."""

    def __init__(self, path: str | Path, read_only: bool = False) -> None:
        self.path, self.read_only = Path(path), read_only
        if self.path.exists() and not self.path.is_dir():
            raise InvalidArgument("a HeroDB database is a directory", path=str(self.path))
        if read_only:
            require_database(self.path)
        else:
            self.path.mkdir(parents=True, exist_ok=True)
        self._con = _connect(self.path / DB_FILE, read_only)
        self._con_lock = threading.Lock()
        ensure_schema(self._con, str(self.path / DB_FILE))
        self._write_lock = threading.Lock()
        self._vectors = None
        if (self.path / "vectors").exists() and not read_only:
            self.vectors.retain(self._committed_versions())

    # -- plumbing ---------------------------------------------------------------------------
    @property
    def vectors(self):
        if self._vectors is None:
            from herodb.vectors import VectorIndex
            self._vectors = VectorIndex(self.path / "vectors")
        return self._vectors

    def cursor(self) -> duckdb.DuckDBPyConnection:
        """A connection of its own (its own transaction), for one reader thread."""
        # the parent connection refuses concurrent calls instead of waiting: serialise the
        # (short) cursor creation against other threads and against close()
        with self._con_lock:
            return self._con.cursor()

    def close(self) -> None:
        with self._con_lock:
            self._con.close()

    def __enter__(self) -> "Database":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _committed_versions(self) -> set[tuple[int, int]]:
        rows = self.cursor().execute("SELECT scene_id, version FROM store.scene_versions "
                                     "WHERE status = 'committed'").fetchall()
        return {(int(a), int(b)) for a, b in rows}

    # -- reading ----------------------------------------------------------------------------
    def scenes(self) -> list[SceneInfo]:
        cur = self.cursor()
        names = [r[0] for r in cur.execute("SELECT name FROM store.scenes ORDER BY name"
                                           ).fetchall()]
        return [self._info(cur, n) for n in names]

    def _info(self, cur: duckdb.DuckDBPyConnection, name: str) -> SceneInfo:
        row = cur.execute("SELECT scene_id, current_version, created_at FROM store.scenes "
                          "WHERE name = ?", [name]).fetchall()
        if not row:
            raise NotFound(f"no scene named {name!r}")
        sid, cur_v, created = row[0]
        versions = tuple(v for (v,) in cur.execute(
            "SELECT version FROM store.scene_versions WHERE scene_id = ? AND status = "
            "'committed' ORDER BY version", [sid]).fetchall())
        counts = {t: cur.execute(f"SELECT count(*) FROM store.{t} WHERE scene_id = ? AND "
                                 "version = ?", [sid, cur_v]).fetchall()[0][0] for t in TABLES}
        return SceneInfo(int(sid), name, int(cur_v), versions, created, counts)

    def scene(self, name: str | None = None, version: int | None = None):
        """The scene `name` (or the only scene) at `version` (default: current)."""
        from herodb.scene import Scene
        cur = self.cursor()
        if name is None:
            names = [r[0] for r in cur.execute("SELECT name FROM store.scenes").fetchall()]
            if len(names) != 1:
                raise InvalidArgument(f"name a scene: the database holds {len(names)} "
                                      f"({', '.join(sorted(names)) or 'none'})", field="scene")
            name = names[0]
        row = cur.execute("SELECT scene_id, current_version FROM store.scenes WHERE name = ?",
                          [name]).fetchall()
        if not row:
            raise NotFound(f"no scene named {name!r}")
        sid, current = row[0]
        if version is None:
            version = current
        meta = cur.execute("SELECT source, params, stats, embeddings FROM store.scene_versions "
                           "WHERE scene_id = ? AND version = ? AND status = 'committed'",
                           [sid, int(version)]).fetchall()
        if not meta:
            raise NotFound(f"scene {name!r} has no version {version}")
        source, params, stats, embeddings = meta[0]
        return Scene(self, int(sid), name, int(version), source=source,
                     params=json.loads(params or "{}"), stats=json.loads(stats or "{}"),
                     embeddings=json.loads(embeddings or "[]"))

    def sql(self, text: str, *, max_rows: int = sqlguard.DEFAULT_MAX_ROWS,
            timeout: float = sqlguard.DEFAULT_TIMEOUT, params: list | None = None,
            hidden: frozenset[str] = frozenset()) -> pa.Table:
        """Run one read-only statement (naming none of the `hidden` tables); see
        `herodb.sql`."""
        return sqlguard.run_read_only(self.cursor(), text, max_rows=max_rows, timeout=timeout,
                                      params=params, hidden=hidden)

    def query(self, text: str, params: dict[str, Any] | None = None, **options) -> pa.Table:
        """Run an HQL query (docs/hql.md)."""
        from herodb.query import execute
        return execute(self, text, params or {}, **options)

    def ingest(self, source, scene: str, format: str | None = None, config=None,
               progress=None) -> int:
        """Build a scene graph from a source (path, or an opened source) and commit it."""
        from ingest.api import ingest
        return ingest(self, source, scene, format=format, config=config, progress=progress)

    # -- writing ----------------------------------------------------------------------------
    def write_scene(self, name: str, graph: SceneGraph) -> int:
        """Validate `graph` and commit it as the next version of scene `name`; returns it."""
        check_scene_name(name)
        self._check_writable()
        tables = validate(graph)
        nodes = node_layers(tables)
        embeddings = validate_embeddings(graph.embeddings, nodes)
        self._check_spaces(embeddings)
        meta = (_dumps(graph.params, "params"), _dumps(graph.stats, "stats"))
        with self._write_lock:
            cur = self.cursor()
            sid, version, new = self._allocate(cur, name)
            try:
                spaces = self._write_vectors(sid, version, embeddings, nodes, tables)
                self._commit_tables(cur, sid, version, name, new, tables, graph.source, meta,
                                    spaces)
            except BaseException:
                self._abandon(cur, sid, version)
                raise
        if embeddings:
            self.vectors.optimize()
        return version

    def _check_writable(self) -> None:
        if self.read_only:
            raise PermissionDenied(f"database {self.path} is open read-only")

    def _check_spaces(self, embeddings: list) -> None:
        if not embeddings:
            return
        known = {s["model_id"]: s["dim"] for s in self.vectors.spaces()}
        for s, vec in embeddings:
            if s.model_id in known and known[s.model_id] != vec.shape[1]:
                raise ValidationError(
                    f"embedding space {s.model_id!r} has dimension {known[s.model_id]}, these "
                    f"vectors have {vec.shape[1]}", table=f"embeddings ({s.model_id})",
                    field="vectors")

    def _allocate(self, cur, name: str) -> tuple[int, int, bool]:
        row = cur.execute("SELECT scene_id, last_version FROM store.scenes WHERE name = ?",
                          [name]).fetchall()
        if row:
            return int(row[0][0]), int(row[0][1]) + 1, False
        sid = cur.execute("SELECT coalesce(max(scene_id), 0) + 1 FROM store.scenes"
                          ).fetchall()[0][0]
        return int(sid), 1, True

    def _write_vectors(self, sid: int, version: int, embeddings: list, nodes: dict,
                       tables: dict[str, pa.Table]) -> list[dict]:
        text_of = _node_texts(tables)
        spaces = []
        for s, vec in embeddings:
            ids = np.asarray(s.node_ids, dtype=np.int64).reshape(-1)
            info = [nodes[int(i)] for i in ids]
            rows = pa.table({
                "scene_id": pa.array(np.full(ids.size, sid), pa.int32()),
                "version": pa.array(np.full(ids.size, version), pa.int32()),
                "layer": pa.array([x[0] for x in info], pa.string()),
                "node_id": pa.array(ids, pa.int64()),
                "floor_id": pa.array([x[1] for x in info], pa.int64()),
                "room_id": pa.array([x[2] for x in info], pa.int64()),
                "label": pa.array([text_of.get(int(i), ("", ""))[0] for i in ids], pa.string()),
                "text": pa.array([text_of.get(int(i), ("", ""))[1] for i in ids], pa.string()),
                "vector": pa.FixedSizeListArray.from_arrays(
                    pa.array(vec.reshape(-1), pa.float32()), vec.shape[1]),
            })
            self.vectors.add(s.model_id, int(vec.shape[1]), rows)
            spaces.append({"model_id": s.model_id, "dim": int(vec.shape[1]),
                           "rows": int(ids.size)})
        return spaces

    def _commit_tables(self, cur, sid: int, version: int, name: str, new: bool,
                       tables: dict[str, pa.Table], source: str, meta: tuple[str, str],
                       spaces: list) -> None:
        now = datetime.now(timezone.utc).replace(tzinfo=None)
        cur.execute("BEGIN TRANSACTION")
        if new:
            cur.execute("INSERT INTO store.scenes VALUES (?, ?, ?, ?, ?, ?)",
                        [sid, name, version, version, now, json.dumps({})])
        else:
            cur.execute("UPDATE store.scenes SET current_version = ?, last_version = ? "
                        "WHERE scene_id = ?", [version, version, sid])
        cur.execute("INSERT INTO store.scene_versions VALUES (?, ?, 'committed', ?, ?, ?, ?, ?)",
                    [sid, version, now, source, *meta, json.dumps(spaces)])
        for table, data in tables.items():
            if data.num_rows == 0:
                continue
            keyed = data.add_column(0, "scene_id", pa.array(np.full(data.num_rows, sid),
                                                            pa.int32()))
            keyed = keyed.add_column(1, "version", pa.array(np.full(data.num_rows, version),
                                                            pa.int32()))
            cur.register("_incoming", keyed)
            cur.execute(f"INSERT INTO store.{table} BY NAME SELECT * FROM _incoming")
            cur.unregister("_incoming")
        cur.execute("COMMIT")

    def _abandon(self, cur, sid: int, version: int) -> None:
        try:
            cur.execute("ROLLBACK")
        except duckdb.Error:
            pass  # no transaction was open
        if (self.path / "vectors").exists():
            self.vectors.delete(sid, version)

    def delete_scene(self, name: str) -> None:
        with self._write_lock:
            cur = self.cursor()
            sid = self._scene_id(cur, name)
            self._delete(cur, sid, None)

    def delete_version(self, name: str, version: int) -> None:
        """Delete one version; deleting the current one makes the newest remaining current,
        deleting the only one deletes the scene."""
        with self._write_lock:
            cur = self.cursor()
            sid = self._scene_id(cur, name)
            versions = [v for (v,) in cur.execute(
                "SELECT version FROM store.scene_versions WHERE scene_id = ? ORDER BY version",
                [sid]).fetchall()]
            if version not in versions:
                raise NotFound(f"scene {name!r} has no version {version}")
            remaining = [v for v in versions if v != version]
            self._delete(cur, sid, version if remaining else None,
                         new_current=max(remaining) if remaining else None)

    def _delete(self, cur, sid: int, version: int | None, new_current: int | None = None
                ) -> None:
        """Delete a whole scene (version None) or one version, then its vector rows."""
        self._check_writable()
        where, args = ("scene_id = ?", [sid]) if version is None else (
            "scene_id = ? AND version = ?", [sid, version])
        cur.execute("BEGIN TRANSACTION")
        for table in (*TABLES, "scene_versions"):
            cur.execute(f"DELETE FROM store.{table} WHERE {where}", args)
        if version is None:
            cur.execute("DELETE FROM store.scenes WHERE scene_id = ?", [sid])
        else:
            cur.execute("UPDATE store.scenes SET current_version = ? WHERE scene_id = ? AND "
                        "current_version = ?", [new_current, sid, version])
        cur.execute("COMMIT")
        self._reclaim_vectors(sid, version)

    def _reclaim_vectors(self, sid: int, version: int | None) -> None:
        if (self.path / "vectors").exists():
            self.vectors.delete(sid, version)
            self.vectors.optimize()

    def _scene_id(self, cur, name: str) -> int:
        row = cur.execute("SELECT scene_id FROM store.scenes WHERE name = ?", [name]).fetchall()
        if not row:
            raise NotFound(f"no scene named {name!r}")
        return int(row[0][0])

    # -- bundles ----------------------------------------------------------------------------
    def export_scene(self, name: str, path: str | Path, version: int | None = None) -> Path:
        from herodb.bundle import export_bundle
        return export_bundle(self.scene(name, version), Path(path))

    def import_scene(self, path: str | Path, name: str | None = None) -> tuple[str, int]:
        from herodb.bundle import import_bundle
        return import_bundle(self, Path(path), name)


def _dumps(value: dict, field: str) -> str:
    """JSON of params/stats; non-finite floats (e.g. "use the default" NaNs) become null."""
    try:
        return json.dumps(_finite(value), allow_nan=False, default=_json_default)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"not JSON-serialisable: {exc}", field=field) from None


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON-serialisable")


def _node_texts(tables: dict[str, pa.Table]) -> dict[int, tuple[str, str]]:
    """node id -> (label, label + caption) for full-text search."""
    out: dict[int, tuple[str, str]] = {}
    for table, idc in (("rooms", "room_id"), ("objects", "object_id")):
        t = tables[table]
        for i, label, caption in zip(t.column(idc).to_pylist(), t.column("label").to_pylist(),
                                     t.column("caption").to_pylist()):
            label = label or ""
            out[i] = (label, " ".join(x for x in (label, caption) if x))
    return out


def open(path: str | Path, read_only: bool = False) -> Database:  # noqa: A001 - herodb.open
    """Open (creating if missing, unless read_only) the HeroDB database directory at `path`."""
    return Database(path, read_only)
