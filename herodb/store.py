"""The embedded database: one directory with `herodb.duckdb` and `vectors/` (LanceDB).

Invariants:
- a scene version is written in one DuckDB transaction that also moves
  `scenes.current_version`, so readers see all of it or none of it;
- a version stores only the rows that differ from the version it follows: each row is valid
  for `[from_version, to_version)` (docs/store.md), and a committed version never changes;
- vector rows are written (and replaced ones closed at the new version) before that commit and
  are only ever read for committed versions; what a write that never committed left is purged
  when the store is next opened; an update records its closes in that commit instead
  (in its version row, which reads exclude, folded into LanceDB in batches);
- one writer at a time per database directory in a process (a lock shared by every handle on
  it; DuckDB's file lock keeps other processes out); readers use their own cursors and are
  never blocked.
"""
from __future__ import annotations

import json
import logging
from concurrent import futures
import threading
import time
import weakref
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

import duckdb
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from herodb import sql as sqlguard
from herodb.dbdir import DB_FILE, locked_error, require_database
from herodb.derived import DerivedCache
from herodb.errors import Aborted, InvalidArgument, NotFound, PermissionDenied, ValidationError
from herodb.model import SceneGraph
from herodb.schema import (OPEN, TABLES, count_version_rows, ensure_schema, has_vector_closes,
                           has_version_rows)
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


NODE_TABLES = {"buildings": "building_id", "floors": "floor_id", "rooms": "room_id",
               "objects": "object_id", "navnodes": "navnode_id"}
# the node ids a changed row of a table names (for the change feed's changed node ids)
NODE_COLUMNS = {**{t: (c,) for t, c in NODE_TABLES.items()}, "edges": ("src", "dst"),
                "floor_maps": ("floor_id",), "points": ("node_id",)}

_WRITE_LOCKS: dict[str, threading.RLock] = {}
_WRITE_LOCKS_GUARD = threading.Lock()
_GENERATIONS: dict[str, int] = {}     # commits per database directory in this process
_SCENE_COMMITS: dict[tuple[str, int], int] = {}     # commits per (directory, scene id)
_SMALL_VECTOR_WRITES: dict[str, int] = {}   # updates that wrote vectors, per directory
OPEN_ROWS_SCENES = 8      # scenes whose open rows a handle keeps: the most recently updated


def _write_lock(path: Path) -> threading.RLock:
    """The writer lock of one database directory, shared by every handle in this process."""
    with _WRITE_LOCKS_GUARD:
        return _WRITE_LOCKS.setdefault(str(path.resolve()), threading.RLock())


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
        self._cursors: weakref.WeakSet = weakref.WeakSet()
        self._local = threading.local()       # per thread: the cursor user SQL runs on
        ensure_schema(self._con, str(self.path / DB_FILE), read_only)
        self._stored_counts = has_version_rows(self._con)
        self._deferred_closes = has_vector_closes(self._con)
        # (model_id, scene_id, version) -> (generation, closed rows): see `_closed_vectors`
        self._closed_cache: dict[tuple, tuple[int, list]] = {}
        self._write_lock = _write_lock(self.path)
        self.derived = DerivedCache()
        # scene name -> (generation, its scenes + current scene_versions row): what every
        # update reads first; valid while no commit happened (this process is the only writer)
        self._heads: dict[str, tuple[int, tuple]] = {}
        # scene id -> its open rows that updates select from (herodb.neighbourhood.OpenRows),
        # patched by each update's commit, dropped at any other commit to the scene
        self._open_rows: dict[int, Any] = {}
        self._key = str(self.path.resolve())
        self._vectors = None
        if not read_only:
            with self._write_lock:
                if (self.path / "vectors").exists():
                    self._repair_vectors()          # folds every deferred close
                if self._deferred_closes:           # folded: the older stores' table goes
                    self.cursor().execute("DROP TABLE store.vector_closes")
                    self._deferred_closes = False

    # -- plumbing ---------------------------------------------------------------------------
    @property
    def vectors(self):
        if self._vectors is None:
            from herodb.vectors import VectorIndex
            vectors = VectorIndex(self.path / "vectors")
            vectors.closed_rows = self._closed_vectors
            self._vectors = vectors
        return self._vectors

    def _closed_vectors(self, model_id: str, scene_id: int | None, version: int | None
                        ) -> list[tuple]:
        """The deferred closes (`_deferred_vector_closes`) of a space, of one scene or all,
        at or before `version` (any if None): what vector reads exclude. Kept per commit
        generation: commits are what add closes (this process is the only writer), and a
        fold only removes closes it wrote into LanceDB, where excluding them again is
        harmless."""
        key, generation = (model_id, scene_id, version), self.generation
        cached = self._closed_cache.get(key)
        if cached is not None and cached[0] == generation:
            return cached[1]
        cur = self.cursor()
        try:
            rows = [tuple(r[1:]) for r in self._deferred_vector_closes(cur, scene_id, version)
                    if r[0] == model_id]
        finally:
            cur.close()
        if len(self._closed_cache) > 256:
            self._closed_cache.clear()
        self._closed_cache[key] = (generation, rows)
        return rows

    def _deferred_vector_closes(self, cur, scene_id: int | None = None,
                                version: int | None = None) -> list[tuple]:
        """(model_id, scene_id, layer, node_id, from_version, to_version) of the vector rows
        updates closed (of one scene, at or before `version`, where given) that LanceDB's
        `to_version` does not say yet: an update lists them in its version row's `changes`
        ("vector_closes"; those of versions above the scene's fold mark, "vectors_folded" in
        `store.scenes.meta`, are deferred), stores written before that in
        `store.vector_closes` (`has_vector_closes`)."""
        def where(version_column: str) -> str:
            return "".join(f" AND v.{c} ?" for c, given in (
                ("scene_id =", scene_id), (f"{version_column} <=", version)) if given is not None)

        params = [p for p in (scene_id, version) if p is not None]
        out = [(model_id, int(sid), layer, int(node), int(frm), int(v))
               for sid, v, closes in cur.execute(
                   "SELECT v.scene_id, v.version, json_extract_string(v.changes, "
                   "'$.vector_closes') AS closes FROM store.scene_versions v JOIN store.scenes "
                   "s ON s.scene_id = v.scene_id WHERE v.version > coalesce(TRY_CAST("
                   "json_extract_string(s.meta, '$.vectors_folded') AS INTEGER), 0) AND "
                   "closes IS NOT NULL" + where("version"), params).fetchall()
               for model_id, layer, node, frm in json.loads(closes)]
        if self._deferred_closes:
            out += [tuple(r) for r in cur.execute(
                "SELECT model_id, scene_id, layer, node_id, from_version, to_version FROM "
                "store.vector_closes v WHERE true" + where("to_version"), params).fetchall()]
        return out

    def _fold_vector_closes(self, sid: int | None = None) -> None:
        """Write the deferred vector closes (of scene `sid`, or all) into LanceDB, then mark
        them folded (the caller holds the write lock): the scenes' fold marks move to their
        last versions (an older store's `store.vector_closes` goes after the writable open's
        fold: `__init__`). A crash between the two leaves
        closes that are both deferred and written: reads exclude such rows twice, the next
        fold writes them again (the same value)."""
        if not (self.path / "vectors").exists():
            return
        cur = self.cursor()
        rows = self._deferred_vector_closes(cur, sid)
        if not rows:
            return
        by_model: dict[str, list[tuple]] = {}
        for model_id, *closed in rows:
            by_model.setdefault(model_id, []).append(tuple(closed))
        for model_id, closed in sorted(by_model.items()):
            self.vectors.fold_closes(model_id, closed)
        scenes = sorted({r[1] for r in rows})
        cur.execute("BEGIN TRANSACTION")
        cur.execute("UPDATE store.scenes SET meta = json_merge_patch(coalesce(meta, '{}'), "
                    "json_object('vectors_folded', last_version)) WHERE scene_id IN "
                    f"({', '.join('?' * len(scenes))})", scenes)
        cur.execute("COMMIT")

    @property
    def generation(self) -> int:
        """Commits to this directory by any handle of this process (the only writer while it
        holds the database): what caches of "the current version of a scene" compare
        against. Set only under the write lock."""
        return _GENERATIONS.get(self._key, 0)

    @generation.setter
    def generation(self, value: int) -> None:
        _GENERATIONS[self._key] = value

    def scene_commits(self, scene_id: int) -> int:
        """Commits to one scene of this directory by any handle of this process (like
        `generation`, for caches of one scene's current rows)."""
        return _SCENE_COMMITS.get((self._key, scene_id), 0)

    def _committed(self, scene_id: int) -> None:
        self.generation += 1
        key = (self._key, scene_id)
        _SCENE_COMMITS[key] = _SCENE_COMMITS.get(key, 0) + 1

    def cursor(self) -> duckdb.DuckDBPyConnection:
        """A connection of its own (its own transaction), for one reader thread."""
        # the parent connection refuses concurrent calls instead of waiting: serialise the
        # (short) cursor creation against other threads and against close()
        with self._con_lock:
            cur = self._con.cursor()
            self._cursors.add(cur)
            return cur

    def close(self) -> None:
        """Close the database; a query still running on one of its cursors (a call its server
        gave up waiting for) is interrupted, since DuckDB refuses to close under it."""
        with self._con_lock:
            for _ in range(500):
                try:
                    self._con.close()
                    return
                except duckdb.ResourceInUseException:
                    for cur in list(self._cursors):
                        try:
                            cur.interrupt()
                        except duckdb.ConnectionException:   # that cursor is closed already
                            pass
                    time.sleep(0.01)
                except duckdb.ConnectionException as exc:
                    if "closed" not in str(exc):
                        raise
                    return          # the refused close went through after all
            self._con.close()

    def __enter__(self) -> "Database":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _repair_vectors(self) -> None:
        """Upgrade schema-1 vector tables once, then purge what uncommitted writes left, and
        fold the closes earlier processes deferred (each folds every 16th vector write, so
        a store written by many short-lived processes would otherwise pile them up)."""
        cur = self.cursor()
        last = {int(a): int(b) for a, b in cur.execute(
            "SELECT scene_id, last_version FROM store.scenes").fetchall()}
        if not cur.execute("SELECT count(*) FROM store.schema_info WHERE key = "
                           "'vector_ranges'").fetchall()[0][0]:
            self.vectors.upgrade(last)
            cur.execute("INSERT INTO store.schema_info VALUES ('vector_ranges', '1')")
        self.vectors.retain(last)
        self._fold_vector_closes()

    # -- reading ----------------------------------------------------------------------------
    def scenes(self) -> list[SceneInfo]:
        """Every scene with its committed versions and the row counts of its current version
        (stored with each version: no counting per call), in one query. A full write stores
        its counts in `store.version_rows`, an update in its version row's `changes` (one
        statement fewer per update)."""
        cur = self.cursor()
        counts = ("store.version_rows" if self._stored_counts else
                  f"({count_version_rows(current_only=True)})")
        per_table = ", ".join(f"sum(rows) FILTER (WHERE table_name = '{t}') AS {t}"
                              for t in TABLES)
        rows = cur.sql(
            "WITH v AS (SELECT scene_id, list(version ORDER BY version) AS versions FROM "
            "store.scene_versions WHERE status = 'committed' GROUP BY scene_id), "
            f"c AS (SELECT scene_id, version, count(*) AS stored, {per_table} FROM {counts} "
            "GROUP BY scene_id, version) "
            f"SELECT s.scene_id, s.name, s.current_version, s.created_at, v.versions, "
            f"c.stored, {', '.join(f'c.{t}' for t in TABLES)}, cv.changes FROM store.scenes s "
            "LEFT JOIN v USING (scene_id) LEFT JOIN c ON c.scene_id = s.scene_id AND "
            "c.version = s.current_version LEFT JOIN store.scene_versions cv ON "
            "cv.scene_id = s.scene_id AND cv.version = s.current_version ORDER BY s.name"
        ).to_arrow_table().to_pydict()
        in_changes = {sid: _changes_counts(changes) for sid, n, changes in zip(
            rows["scene_id"], rows["stored"], rows["changes"]) if n is None}
        missing = [sid for sid, got in in_changes.items() if got is None]
        counted = self._count_current(cur, missing) if missing else {}
        return [SceneInfo(sid, name, cur_v, tuple(versions or ()), created,
                          (counted[sid] if in_changes[sid] is None else in_changes[sid])
                          if stored is None else
                          {t: int(n or 0) for t, n in zip(TABLES, ns)})
                for sid, name, cur_v, created, versions, stored, *ns in zip(
                    *(rows[c] for c in ("scene_id", "name", "current_version", "created_at",
                                        "versions", "stored", *TABLES)))]

    @staticmethod
    def _count_current(cur, scene_ids: list[int]) -> dict[int, dict[str, int]]:
        """Row counts of these scenes' current versions from their validity ranges (versions
        a HeroDB without `store.version_rows` committed into this store)."""
        out: dict[int, dict[str, int]] = {sid: dict.fromkeys(TABLES, 0) for sid in scene_ids}
        cur.register("_uncounted", pa.table({"scene_id": pa.array(scene_ids, pa.int32())}))
        for sid, _, table, n in cur.execute(
                f"SELECT * FROM ({count_version_rows(current_only=True)}) WHERE scene_id IN "
                "(SELECT scene_id FROM _uncounted)").fetchall():
            out[int(sid)][table] = int(n)
        cur.unregister("_uncounted")
        return out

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

    def changes(self, name: str, after_version: int = 0, limit: int = 1000) -> list[dict]:
        """The committed versions of scene `name` newer than `after_version`, oldest first:
        {version, ops, nodes (changed node ids), created_at} (the change feed)."""
        cur = self.cursor()
        sid = self._scene_id(cur, name)
        rows = cur.execute(
            "SELECT version, changes, created_at FROM store.scene_versions WHERE scene_id = ? "
            "AND version > ? AND status = 'committed' ORDER BY version LIMIT ?",
            [sid, int(after_version), int(limit)]).fetchall()
        out = []
        for version, changes, created in rows:
            c = json.loads(changes) if changes else {"ops": ["write_scene"], "nodes": []}
            out.append({"version": int(version), "ops": c["ops"], "nodes": c["nodes"],
                        "created_at": created})
        return out

    def watch(self, name: str, from_version: int | None = None, *, poll: float = 0.1,
              stop: threading.Event | None = None, active=None):
        """Yield each new committed version of `name` (as `changes` gives it), exactly once
        and in order: those after `from_version` (default: the current one), then each one
        as it commits, until `stop` is set or `active()` turns false."""
        after = self.scene(name).version if from_version is None else int(from_version)
        stop = stop or threading.Event()
        while not stop.is_set() and (active is None or active()):
            batch = self.changes(name, after)
            for change in batch:
                yield change
                after = change["version"]
            if not batch:
                stop.wait(poll)

    def sql(self, text: str, *, max_rows: int = sqlguard.DEFAULT_MAX_ROWS,
            timeout: float = sqlguard.DEFAULT_TIMEOUT, params: list | None = None,
            hidden: frozenset[str] = frozenset()) -> pa.Table:
        """Run one read-only statement (naming none of the `hidden` tables); see
        `herodb.sql`."""
        return sqlguard.run_read_only(self._sql_cursor(), text, max_rows=max_rows,
                                      timeout=timeout, params=params, hidden=hidden)

    def _sql_cursor(self) -> duckdb.DuckDBPyConnection:
        """This thread's cursor for `sql`, kept between calls so that limits which did not
        change are not set again (each statement rolls its own transaction back)."""
        cur = getattr(self._local, "sql", None)
        if cur is None:
            cur = self._local.sql = self.cursor()
        return cur

    def query(self, text: str, params: dict[str, Any] | None = None, write: bool = False,
              **options) -> pa.Table | int:
        """Run an HQL query (docs/hql.md). A write (SET, DELETE, CREATE) runs only with
        `write=True`; it commits one new version and returns it."""
        from herodb.query import execute
        from herodb.query.writes import compile_write, is_write
        if isinstance(text, str) and is_write(text):
            if not write:
                raise PermissionDenied("this HQL query writes (SET, DELETE or CREATE); "
                                       "run it with write=True")
            scene, ops = compile_write(text, params or {})
            return self.update(self.scene(scene).name, ops)
        if write:
            raise InvalidArgument("write=True needs a write clause (SET, DELETE or CREATE)",
                                  field="write")
        return execute(self, text, params or {}, **options)

    def ingest(self, source, scene: str, format: str | None = None, config=None,
               progress=None) -> int:
        """Build a scene graph from a source (path, or an opened source) and commit it."""
        from ingest.api import ingest
        return ingest(self, source, scene, format=format, config=config, progress=progress)

    # -- writing ----------------------------------------------------------------------------
    def write_scene(self, name: str, graph: SceneGraph) -> int:
        """Validate `graph` and commit it as the next version of scene `name`; returns it.
        Only rows that differ from the current version are stored anew."""
        check_scene_name(name)
        self._check_writable()
        tables = validate(graph)
        nodes = node_layers(tables)
        embeddings = validate_embeddings(graph.embeddings, nodes)
        self._check_spaces(embeddings)
        meta = (_dumps(graph.params, "params"), _dumps(graph.stats, "stats"))
        with self._write_lock:
            return self._commit(name, tables, nodes, embeddings, graph.source, meta,
                                ops=["write_scene"])

    def update(self, scene: str, ops: list[dict], expected_version: int | None = None) -> int:
        """Apply typed ops (herodb.updates) to the current version of `scene` and commit the
        result as one new version; returns it. A stale `expected_version` raises Aborted.
        Only the rows the ops can read or change are loaded and compared
        (herodb.neighbourhood); vectors are read and written only for nodes whose vector row
        can differ."""
        from herodb.updates import parse_ops
        if expected_version is not None and (isinstance(expected_version, bool) or
                                             not isinstance(expected_version, int)):
            raise InvalidArgument(f"expected an integer version, got {expected_version!r}",
                                  field="expected_version")
        self._check_writable()
        with self._write_lock:
            cur = self.cursor()
            head = self._head(cur, scene)
            sid, current, last = head[:3]
            if expected_version is not None and expected_version != current:
                raise Aborted(f"scene {scene!r} is at version {current}, not the expected "
                              f"version {expected_version}; re-read it and retry")
            parsed = parse_ops(ops)        # after the version check, as a stale read is told
            if current != last:        # open rows are not the current version's: full copy
                return self._update_whole(self.scene(scene), parsed)
            return self._update_part(cur, scene, sid, current, head[3:], parsed)

    def _head(self, cur, name: str) -> tuple:
        """(scene_id, current_version, last_version, source, params, stats, embeddings,
        rows per table) of scene `name`'s current version, read once per commit generation
        (the caller holds the write lock). Rows per table: {} if the version has no stored
        counts (committed by a HeroDB that kept none)."""
        cached = self._heads.get(name)
        if cached is not None and cached[0] == self.generation:
            return cached[1]
        row = cur.execute(
            "SELECT s.scene_id, s.current_version, s.last_version, v.source, v.params, "
            "v.stats, v.embeddings, v.changes FROM store.scenes s JOIN store.scene_versions v "
            "ON v.scene_id = s.scene_id AND v.version = s.current_version WHERE s.name = ?",
            [name]).fetchall()
        if not row:
            raise NotFound(f"no scene named {name!r}")
        sid, current = int(row[0][0]), int(row[0][1])
        counts = _changes_counts(row[0][7])
        if counts is None:
            counts = dict(cur.execute("SELECT table_name, rows FROM store.version_rows WHERE "
                                      "scene_id = ? AND version = ?", [sid, current]).fetchall())
        head = (sid, current, int(row[0][2]), *row[0][3:7], counts)
        self._heads[name] = (self.generation, head)
        return head

    def _update_part(self, cur, name: str, sid: int, current: int, meta: tuple,
                     parsed: list) -> int:
        from herodb.neighbourhood import OpenRows, changed_tables, load_part, load_structure
        from herodb.updates import apply_ops, reembed
        source, params, stats, spaces, counts = meta
        params, spaces = json.loads(params or "{}"), json.loads(spaces or "[]")
        structure = self.derived.get(sid, current, "structure",
                                     lambda: load_structure(cur, sid, current))
        rows = self._open_rows.pop(sid, None)     # back only once this update committed
        if rows is None or rows.generation != self.scene_commits(sid):
            rows = OpenRows(cur, sid, self.scene_commits(sid))
        prefetch = self._prefetch_vectors(sid, spaces, parsed, rows)
        part = load_part(cur, sid, rows, structure, params, parsed)
        world = apply_ops(part.graph, params, parsed, part.next_id.take)
        tables = changed_tables(part, validate(world.g, outside=part.outside, only=part.old))
        nodes = node_layers(tables)
        moved = _vector_changes(part.old, tables, world.new_text) if spaces else set()
        embeddings, old_vectors = [], {}
        if moved:
            world.g.embeddings, old_vectors = self._part_embeddings(sid, spaces, moved, nodes,
                                                                    rows, prefetch)
            reembed(world)
            embeddings = validate_embeddings(world.g.embeddings, nodes)
        elif prefetch is not None:
            prefetch.result()          # the worker must not still write into `rows`
        meta = (_dumps(params, "params"), stats or json.dumps({}))
        patches: list = []
        version = self._commit_part(cur, name, sid, current, tables, nodes, embeddings,
                                    source or "client", meta, [op.kind for op in parsed],
                                    part.old, old_vectors, spaces, counts, patches)
        for table, gone, fresh in patches:
            rows.patch(table, gone, fresh)
        if "points" in tables:
            rows.patch_points(part.old["points"], tables["points"])
        rows.generation = self.scene_commits(sid)
        self._open_rows[sid] = rows                # popped above: now the newest entry
        while len(self._open_rows) > OPEN_ROWS_SCENES:
            self._open_rows.pop(next(iter(self._open_rows)))
        self.derived.put(sid, version, "structure", structure)     # no op changes it
        nav = self.derived.peek(sid, current, "nav_graph")
        if nav is not None and _same_nav_graph(part.old, tables):
            self.derived.put(sid, version, "nav_graph", nav)
        return version

    def _update_whole(self, base, parsed: list) -> int:
        """An update applied to the whole current version, committed as a full copy."""
        from herodb.updates import apply_ops, reembed
        graph = base.graph()
        world = apply_ops(graph, graph.params, parsed)
        reembed(world)
        tables = validate(world.g)
        nodes = node_layers(tables)
        embeddings = validate_embeddings(world.g.embeddings, nodes)
        meta = (_dumps(graph.params, "params"), _dumps(graph.stats, "stats"))
        return self._commit(base.name, tables, nodes, embeddings, base.source or "client", meta,
                            ops=[op.kind for op in parsed], base_version=base.version)

    def _prefetch_vectors(self, sid: int, spaces: list[dict], parsed: list, rows):
        """Start reading the open vector rows of the scene into `rows` (OpenRows), on the
        vector worker while the part is selected, where the ops usually change the vector
        rows of the objects they name (a new label, room or removal) and `rows` lacks a
        space: a future, or None."""
        missing = [s["model_id"] for s in spaces
                   if _keeps_vectors(s) and not rows.has_vectors(s["model_id"])]
        if not missing or not any(op.kind in ("set_label", "move_object", "remove_object")
                                  for op in parsed):
            return None

        def read() -> None:
            for model_id in missing:
                rows.add_vectors(model_id, self.vectors.open_rows(model_id, sid))
        return _VECTOR_WRITER.submit(read)

    def _part_embeddings(self, sid: int, spaces: list[dict], ids: set[int], nodes: dict,
                         rows, prefetch=None) -> tuple[list, dict[str, pa.Table]]:
        """The open vectors of nodes `ids` still in the version, per space, and the open
        vector rows of `ids`, per model id: selected from `rows` (with `_rid`, their place
        there; read into it first where the prefetch did not), or read from LanceDB for a
        space too large to keep."""
        from herodb.model import EmbeddingSet
        if prefetch is not None:
            prefetch.result()
        out, old = [], {}
        for s in spaces:
            if not _keeps_vectors(s):
                t = old[s["model_id"]] = self.vectors.open_rows(s["model_id"], sid, ids)
            else:
                if not rows.has_vectors(s["model_id"]):
                    rows.add_vectors(s["model_id"], self.vectors.open_rows(s["model_id"], sid))
                t = old[s["model_id"]] = rows.select_vectors(s["model_id"], ids)
            keep = [i for i, n in enumerate(t.column("node_id").to_pylist()) if n in nodes]
            t = take_rows(t, keep)
            vec = t.column("vector").combine_chunks().flatten().to_numpy(zero_copy_only=False)
            out.append(EmbeddingSet(s["model_id"], np.asarray(t.column("node_id").to_pylist(),
                                                              np.int64),
                                    np.asarray(vec, np.float32).reshape(len(t), s["dim"]).copy()))
        return out, old

    def report_interaction(self, scene: str, object_id: int, succeeded: bool,
                           new_centroid=None, expected_version: int | None = None) -> int:
        """`Scene.report_interaction` on the current version of `scene`."""
        return self.scene(scene).report_interaction(object_id, succeeded, new_centroid,
                                                    expected_version=expected_version)

    def _commit(self, name: str, tables: dict[str, pa.Table], nodes: dict, embeddings: list,
                source: str, meta: tuple[str, str], *, ops: list[str],
                base_version: int | None = None) -> int:
        """Commit validated tables (the whole version) as the next version (the caller holds
        the write lock). `base_version`: the version the tables were derived from; refused if
        no longer current, like a stale `expected_version`."""
        cur = self.cursor()
        sid, version, new, base = self._allocate(cur, name)
        if not new:     # its vector writes close open rows in LanceDB directly
            self._fold_vector_closes(sid)
        current = None if new else self._current(cur, sid)
        if base_version is not None and base_version != current:
            raise Aborted(f"scene {name!r} is at version {current}, not the read version "
                          f"{base_version}; re-read it and retry")
        try:
            cur.execute("BEGIN TRANSACTION")
            spaces = self._write_vectors(sid, version, base, embeddings, nodes, tables)
            changed: set[int] = set()
            for table, data in tables.items():
                changed |= self._write_rows(cur, table, sid, version, base, data)
            self._record_counts(cur, sid, version, tables)
            self._finish(cur, sid, version, name, new, source, meta, spaces,
                         {"ops": ops, "nodes": sorted(changed)})
        except BaseException:
            self._abandon(cur, sid, version)
            raise
        if (self.path / "vectors").exists():
            self.vectors.optimize()
        return version

    def _commit_part(self, cur, name: str, sid: int, base: int, tables: dict[str, pa.Table],
                     nodes: dict, embeddings: list, source: str, meta: tuple[str, str],
                     ops: list[str], old: dict[str, pa.Table],
                     old_vectors: dict[str, pa.Table], base_spaces: list[dict],
                     base_counts: dict[str, int], patches: list) -> int:
        """Commit an update's part (herodb.neighbourhood) as version base + 1 (the caller
        holds the write lock and read `base` as current and last under it). Only the part's
        loaded rows `old` are compared; what the open rows lose and gain is appended to
        `patches` as (table, `_rid`s gone, rows added) for the tables with `_rid`. The vector
        rows replacing `old_vectors` are added on a worker thread while every DuckDB statement
        of the version is run (the closes of `old_vectors` among them, deferred), and the
        COMMIT waits for them (vectors land before the version does)."""
        version = base + 1
        vectors = None
        try:
            spaces = base_spaces
            if old_vectors:
                writes, spaces = self._part_vector_writes(sid, version, embeddings, nodes,
                                                          tables, old_vectors, base_spaces,
                                                          patches)
                vectors = _VECTOR_WRITER.submit(self._add_vectors, writes)
            cur.execute("BEGIN TRANSACTION")
            changed: set[int] = set()
            deltas: dict[str, int] = {}
            for table, data in tables.items():
                changed |= _write_part_rows(cur, table, sid, version, data, old[table], deltas,
                                            patches)
            # the new version's rows per table: the base's changed by what the part's write
            # added less what it closed (none if the base has none), kept in its version row
            counts = {t: n + deltas.get(t, 0) for t, n in base_counts.items()}
            closes = _vector_closes(writes) if old_vectors else []
            self._finish(cur, sid, version, name, False, source, meta, spaces,
                         {"ops": ops, "nodes": sorted(changed),
                          **({"rows": counts} if counts else {}),
                          **({"vector_closes": closes} if closes else {})},
                         before_commit=None if vectors is None else vectors.result)
        except BaseException:
            if vectors is not None:
                futures.wait([vectors])      # abandon only what it finished writing
            self._abandon(cur, sid, version)
            raise
        self._heads[name] = (self.generation, (sid, version, version, source, meta[0], meta[1],
                                               json.dumps(spaces), counts))
        if old_vectors:
            self._after_small_vector_write()
        return version

    def _after_small_vector_write(self) -> None:
        """Small updates leave a fragment or two per write and defer their closes: every 16th
        such write in this process (counting fragments costs more than the write) folds the
        closes in and compacts once enough fragments piled up."""
        n = _SMALL_VECTOR_WRITES[self._key] = _SMALL_VECTOR_WRITES.get(self._key, 0) + 1
        if n % 16 == 0:
            self._fold_vector_closes()
            self.vectors.optimize(max_fragments=16)

    @staticmethod
    def _record_counts(cur, sid: int, version: int, tables: dict[str, pa.Table]) -> None:
        """Store the rows per table of the new version (`tables` is all of it)."""
        cur.execute("INSERT INTO store.version_rows VALUES "
                    + ", ".join(["(?, ?, ?, ?)"] * len(tables)),
                    [x for name, t in tables.items() for x in (sid, version, name, t.num_rows)])

    def _check_writable(self) -> None:
        if self.read_only:
            raise PermissionDenied(f"database {self.path} is open read-only")

    @staticmethod
    def _current(cur, sid: int) -> int:
        return int(cur.execute("SELECT current_version FROM store.scenes WHERE scene_id = ?",
                               [sid]).fetchall()[0][0])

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

    def _allocate(self, cur, name: str) -> tuple[int, int, bool, int | None]:
        """(scene id, new version, new scene?, base): base is the version whose open rows the
        new one is a delta against, None for a full write (a new scene, or one whose newest
        versions were deleted so its open rows are not the current version's)."""
        row = cur.execute("SELECT scene_id, current_version, last_version FROM store.scenes "
                          "WHERE name = ?", [name]).fetchall()
        if row:
            sid, current, last = (int(x) for x in row[0])
            return sid, last + 1, False, current if current == last else None
        sid = cur.execute("SELECT coalesce(max(scene_id), 0) + 1 FROM store.scenes"
                          ).fetchall()[0][0]
        return int(sid), 1, True, None

    def _write_rows(self, cur, table: str, sid: int, version: int, base: int | None,
                    data: pa.Table) -> set[int]:
        """Close the open rows of `table` that `data` (all of the new version's) no longer
        has, insert the rows it adds; returns the node ids whose rows changed."""
        cols = data.column_names
        changed: set[int] = set()
        if base is None:
            cur.execute(f"UPDATE store.{table}_rows SET to_version = ? WHERE scene_id = ? AND "
                        "to_version = ?", [version, sid, OPEN])
            fresh = list(range(data.num_rows))
        else:
            old = cur.sql(f"SELECT rowid AS _rid, {', '.join(cols)} FROM "
                          f"store.{table}_rows WHERE scene_id = ? AND to_version = ?",
                          params=[sid, OPEN]).to_arrow_table()
            gone, fresh = _diff(old.select(cols), data)
            if gone:
                changed |= _named_nodes(old.take(pa.array(gone, pa.int64())), table)
                rids = ", ".join(str(int(r)) for r in old.column("_rid").take(gone).to_pylist())
                cur.execute(f"UPDATE store.{table}_rows SET to_version = ? WHERE rowid IN "
                            f"({rids})", [version])
        if fresh:
            rows = take_rows(data, fresh)
            changed |= _named_nodes(rows, table)
            _insert_open(cur, table, sid, version, rows)
        return changed

    def _write_vectors(self, sid: int, version: int, base: int | None, embeddings: list,
                       nodes: dict, tables: dict[str, pa.Table]) -> list[dict]:
        """Add the vector rows that differ from the open ones and close those they replace,
        in every space (spaces the new version lacks are closed for this scene)."""
        text_of = _node_texts(tables)
        spaces = []
        kept = set()
        for s, vec in embeddings:
            rows = _vector_rows(sid, version, s, vec, nodes, text_of)
            known = self._dim_of(s.model_id)
            if known is not None and base is not None:
                rows = take_rows(rows, self._close_replaced(
                    s.model_id, sid, version, self.vectors.open_rows(s.model_id, sid), rows))
            elif known is not None:
                self.vectors.close(s.model_id, sid, version, None)
            self.vectors.append(s.model_id, int(vec.shape[1]), rows)
            kept.add(s.model_id)
            spaces.append({"model_id": s.model_id, "dim": int(vec.shape[1]),
                           "rows": int(len(s.node_ids))})
        if (self.path / "vectors").exists():
            for space in self.vectors.spaces():
                if space["model_id"] not in kept:
                    self.vectors.close(space["model_id"], sid, version, None)
        return spaces

    def _part_vector_writes(self, sid: int, version: int, embeddings: list, nodes: dict,
                            tables: dict[str, pa.Table], old: dict[str, pa.Table],
                            base_spaces: list[dict], patches: list
                            ) -> tuple[list[tuple[str, int, pa.Table, pa.Table]], list[dict]]:
        """What `_write_vectors` writes for a part: `embeddings` holds, in every space of the
        base version, the vectors of the part's nodes whose rows can differ, `old` their open
        rows (with `_rid`). Returns (model id, dim, the open rows that close, rows to add) per
        space and the new version's spaces (row counts follow the changes), and
        appends what the open vector rows lose and gain to `patches`."""
        from herodb.neighbourhood import vector_key
        text_of = _node_texts(tables)
        by_model = {s.model_id: (s, vec) for s, vec in embeddings}
        writes, spaces = [], []
        for space in base_spaces:
            s, vec = by_model[space["model_id"]]
            rows = _vector_rows(sid, version, s, vec, nodes, text_of)
            before = old[s.model_id]
            gone, fresh = _diff(before.select(_VECTOR_SAME), rows.select(_VECTOR_SAME))
            closed, added = take_rows(before, gone), take_rows(rows, fresh)
            writes.append((s.model_id, int(vec.shape[1]), closed, added))
            if "_rid" in before.column_names:
                patches.append((vector_key(s.model_id), closed.column("_rid").to_pylist(), added))
            spaces.append({**space, "rows": int(space["rows"]) + len(fresh) - len(gone)})
        return writes, spaces

    def _add_vectors(self, writes: list[tuple[str, int, pa.Table, pa.Table]]) -> None:
        """Add the rows of `_part_vector_writes`' plan (its closes are deferred:
        `_vector_closes`)."""
        for model_id, dim, _, fresh in writes:
            self.vectors.append(model_id, dim, fresh)

    def _close_replaced(self, model_id: str, sid: int, version: int, old: pa.Table,
                        rows: pa.Table) -> list[int]:
        """Close the open rows `old` that `rows` lacks; returns the indices of the rows of
        `rows` that `old` lacks."""
        gone, fresh = _diff(old.select(_VECTOR_SAME), rows.select(_VECTOR_SAME))
        if gone:
            self.vectors.close(model_id, sid, version,
                               old.column("node_id").take(gone).to_pylist())
        return fresh

    def _dim_of(self, model_id: str) -> int | None:
        if not (self.path / "vectors").exists():
            return None
        return self.vectors.dims().get(model_id)

    def _finish(self, cur, sid: int, version: int, name: str, new: bool, source: str,
                meta: tuple[str, str], spaces: list, changes: dict,
                before_commit: Callable[[], Any] | None = None) -> None:
        """Record the version and commit; `before_commit` (waiting for its vector rows to
        land) runs last before the COMMIT."""
        now = datetime.now(timezone.utc).replace(tzinfo=None)
        if new:
            cur.execute("INSERT INTO store.scenes VALUES (?, ?, ?, ?, ?, ?)",
                        [sid, name, version, version, now, json.dumps({})])
        else:
            cur.execute("UPDATE store.scenes SET current_version = ?, last_version = ? "
                        "WHERE scene_id = ?", [version, version, sid])
        cur.execute("INSERT INTO store.scene_versions (scene_id, version, status, created_at, "
                    "source, params, stats, embeddings, changes) VALUES "
                    "(?, ?, 'committed', ?, ?, ?, ?, ?, ?)",
                    [sid, version, now, source, *meta, json.dumps(spaces), json.dumps(changes)])
        if before_commit is not None:
            before_commit()
        cur.execute("COMMIT")
        self._committed(sid)

    def _abandon(self, cur, sid: int, version: int) -> None:
        try:
            cur.execute("ROLLBACK")
        except duckdb.Error:
            pass  # no transaction was open
        if (self.path / "vectors").exists():
            self.vectors.abandon(sid, version)

    def delete_scene(self, name: str) -> None:
        self._check_writable()
        with self._write_lock:
            cur = self.cursor()
            sid = self._scene_id(cur, name)
            cur.execute("BEGIN TRANSACTION")
            for table in TABLES:
                cur.execute(f"DELETE FROM store.{table}_rows WHERE scene_id = ?", [sid])
            cur.execute("DELETE FROM store.scene_versions WHERE scene_id = ?", [sid])
            cur.execute("DELETE FROM store.version_rows WHERE scene_id = ?", [sid])
            cur.execute("DELETE FROM store.scenes WHERE scene_id = ?", [sid])
            cur.execute("COMMIT")
            self._committed(sid)
            self._open_rows.pop(sid, None)
            self.derived.forget(sid)
            if (self.path / "vectors").exists():
                self.vectors.delete(sid)
                self.vectors.optimize()

    def delete_version(self, name: str, version: int) -> None:
        """Delete one version; deleting the current one makes the newest remaining current,
        deleting the only one deletes the scene."""
        with self._write_lock:
            cur = self.cursor()
            sid = self._scene_id(cur, name)
            versions = self._versions(cur, sid)
            if version not in versions:
                raise NotFound(f"scene {name!r} has no version {version}")
            remaining = [v for v in versions if v != version]
            if not remaining:
                self.delete_scene(name)
                return
            self._drop_versions(cur, sid, [version], max(remaining))

    def compact(self, name: str, keep: int) -> dict[str, int]:
        """Drop all but the newest `keep` versions of a scene and the rows and vector rows
        only they read; returns {"versions": dropped, "rows": table rows deleted}."""
        if isinstance(keep, bool) or not isinstance(keep, int) or keep < 1:
            raise InvalidArgument(f"keep must be a positive integer, got {keep!r}", field="keep")
        with self._write_lock:
            cur = self.cursor()
            sid = self._scene_id(cur, name)
            versions = self._versions(cur, sid)
            drop = versions[:-keep]
            if not drop:
                return {"versions": 0, "rows": 0}
            return {"versions": len(drop),
                    "rows": self._drop_versions(cur, sid, drop, versions[-1])}

    @staticmethod
    def _versions(cur, sid: int) -> list[int]:
        return [int(v) for (v,) in cur.execute(
            "SELECT version FROM store.scene_versions WHERE scene_id = ? ORDER BY version",
            [sid]).fetchall()]

    def _drop_versions(self, cur, sid: int, drop: list[int], newest: int) -> int:
        """Delete versions `drop` (the newest remaining, `newest`, becomes current if the
        current one goes) and every row no remaining version reads; returns rows deleted."""
        self._check_writable()
        self._fold_vector_closes(sid)     # the vector rows' ranges say what to collect
        cur.execute("BEGIN TRANSACTION")
        cur.execute("DELETE FROM store.scene_versions WHERE scene_id = ? AND version IN "
                    f"({', '.join('?' * len(drop))})", [sid, *drop])
        cur.execute("DELETE FROM store.version_rows WHERE scene_id = ? AND version IN "
                    f"({', '.join('?' * len(drop))})", [sid, *drop])
        cur.execute("UPDATE store.scenes SET current_version = ? WHERE scene_id = ? AND "
                    f"current_version IN ({', '.join('?' * len(drop))})", [newest, sid, *drop])
        deleted = 0
        for table in TABLES:
            deleted += cur.execute(
                f"DELETE FROM store.{table}_rows r WHERE scene_id = ? AND NOT EXISTS (SELECT 1 "
                "FROM store.scene_versions v WHERE v.scene_id = r.scene_id AND v.version >= "
                "r.from_version AND v.version < r.to_version)", [sid]).fetchall()[0][0]
        cur.execute("COMMIT")
        self._committed(sid)
        for version in drop:
            self.derived.forget(sid, version)
        if (self.path / "vectors").exists():
            self.vectors.collect(sid, self._versions(cur, sid))
            self.vectors.optimize()
        return int(deleted)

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


# The most vector bytes of one space that an update's OpenRows keeps in memory; the vector rows
# of larger spaces are read per update (a LanceDB query of the changed nodes).
_VECTOR_COPY_MAX_BYTES = 256 << 20


def _keeps_vectors(space: dict) -> bool:
    return int(space["rows"]) * int(space["dim"]) * 4 <= _VECTOR_COPY_MAX_BYTES


# Few rows go in as one parametrised VALUES statement: registering an Arrow table costs more
# than the insert itself.
_VALUES_MAX_ROWS = 32
# Adds an update's vector rows while its DuckDB rows are written (one at a time: writes
# to a directory are serialised by its write lock anyway).
_VECTOR_WRITER = futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="herodb-vectors")


def _write_part_rows(cur, table: str, sid: int, version: int, data: pa.Table, old: pa.Table,
                     deltas: dict[str, int], patches: list) -> set[int]:
    """Close the loaded open rows `old` of `table` that the part's new rows `data` no longer
    have and insert the rows it adds; returns the node ids whose rows changed, sets rows added
    less rows closed as `deltas[table]`, appends the change of `old`'s `_rid`s to `patches`.
    Rows are closed by key (`ROW_KEYS`), every open row of the key: a row the part loads, it
    loads with every open row of its key, so rows of a gone row's key that stay (a repeated
    edge) are closed with it and added again."""
    from herodb.neighbourhood import ROW_KEYS
    cols = data.column_names
    gone, fresh = _diff(old.select(cols), data)
    deltas[table] = len(fresh) - len(gone)
    changed = _named_nodes(take_rows(old, gone), table) | _named_nodes(take_rows(data, fresh), table)
    key = ROW_KEYS[table]
    again: list[int] = []
    if gone:
        keys = _row_keys(old.select(key))
        closed, dropped = {keys[i] for i in gone}, set(gone)
        again = [i for i, k in enumerate(keys) if k in closed and i not in dropped]
        marks = ", ".join(["(" + ", ".join("?" * len(key)) + ")"] * len(closed))
        cur.execute(f"UPDATE store.{table}_rows SET to_version = ? WHERE scene_id = ? AND "
                    f"to_version = ? AND ({', '.join(key)}) IN ({marks})",
                    [version, sid, OPEN, *(v for k in sorted(closed) for v in k)])
    added = take_rows(data, fresh)
    if again:
        added = pa.concat_tables([added, take_rows(old.select(cols), again).cast(data.schema)])
    if added.num_rows:
        _insert_open(cur, table, sid, version, added)
    if "_rid" in old.column_names and (gone or added.num_rows):
        patches.append((table, take_rows(old, gone + again).column("_rid").to_pylist(), added))
    return changed


def _insert_open(cur, table: str, sid: int, version: int, rows: pa.Table) -> None:
    """Insert `rows` of `table` as open rows of scene `sid` from `version` on."""
    _insert(cur, f"store.{table}_rows", rows,
            {"scene_id": sid, "from_version": version, "to_version": OPEN})


def _insert(cur, table: str, rows: pa.Table, fixed: dict[str, int] | None = None) -> None:
    """Insert `rows` into `table`, with the integer columns `fixed` (the same in every row)
    first."""
    fixed = fixed or {}
    n = rows.num_rows
    if n <= _VALUES_MAX_ROWS:
        cols = ", ".join([*fixed, *rows.column_names])
        marks = "(" + ", ".join([*(str(int(v)) for v in fixed.values()),
                                 *"?" * rows.num_columns]) + ")"
        cur.execute(f"INSERT INTO {table} ({cols}) VALUES " + ", ".join([marks] * n),
                    [v for row in rows.to_pylist() for v in row.values()])
        return
    for i, (name, value) in enumerate(fixed.items()):
        rows = rows.add_column(i, name, pa.array(np.full(n, value), pa.int32()))
    cur.register("_incoming", rows)
    cur.execute(f"INSERT INTO {table} BY NAME SELECT * FROM _incoming")
    cur.unregister("_incoming")


def _vector_closes(writes: list[tuple[str, int, pa.Table, pa.Table]]) -> list[list]:
    """[model_id, layer, node_id, from_version] of each open vector row an update's vector
    writes close: kept in its version row (LanceDB learns them at the next fold; until then
    reads exclude them, `Database._deferred_vector_closes`)."""
    return [[model_id, layer, node, version] for model_id, _, closed, _ in writes
            for layer, node, version in zip(*(closed.column(c).to_pylist()
                                              for c in ("layer", "node_id", "version")))]


def _changes_counts(changes: str | None) -> dict[str, int] | None:
    """The rows per table an update stored in its version's `changes` (None if it has
    none: a full write's are in `store.version_rows`)."""
    rows = json.loads(changes).get("rows") if changes else None
    return None if rows is None else {t: int(n) for t, n in rows.items()}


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


_VECTOR_SAME = ["node_id", "layer", "floor_id", "room_id", "label", "text", "vector"]


def _diff(old: pa.Table, new: pa.Table) -> tuple[list[int], list[int]]:
    """Rows of `old` that `new` lacks and rows of `new` that `old` lacks, as indices (equal
    columns, as multisets: duplicate rows are matched one to one)."""
    pool: dict[tuple, list[int]] = {}
    for i, key in enumerate(_row_keys(old)):
        pool.setdefault(key, []).append(i)
    fresh = []
    for i, key in enumerate(_row_keys(new)):
        matches = pool.get(key)
        if matches:
            matches.pop()
        else:
            fresh.append(i)
    gone = sorted(i for rows in pool.values() for i in rows)
    return gone, fresh


def take_rows(table: pa.Table, rows: list[int]) -> pa.Table:
    """Rows `rows` of `table`, in that order. An update reads and writes a few rows: all of
    them, none, or one-row slices joined cost far less than `take`, which runs its kernel per
    column and first copies a chunked table (the open-row copy after patches) into one."""
    if len(rows) == table.num_rows and rows == list(range(table.num_rows)):
        return table
    if len(rows) <= 1:
        return table.slice(rows[0] if rows else 0, len(rows))
    chunked = table.column(0).num_chunks > 1
    if len(rows) <= (_SLICES_MAX_ROWS if chunked else _SLICES_MAX_ROWS_ONE_CHUNK):
        return pa.concat_tables([table.slice(i, 1) for i in rows])
    return table.take(pa.array(rows, pa.int64()))


_SLICES_MAX_ROWS = 64             # a chunked table: slices spare `take`'s copy of the chunks
_SLICES_MAX_ROWS_ONE_CHUNK = 8    # one chunk: slices beat `take`'s kernels up to here


def _row_keys(table: pa.Table) -> list[tuple]:
    columns = [_column_keys(table.column(c)) for c in table.column_names]
    return list(zip(*columns)) if columns else []


def _column_keys(column: pa.ChunkedArray) -> list:
    if pa.types.is_fixed_size_list(column.type):   # vectors: compare their bytes
        flat = column.combine_chunks().flatten().to_numpy(zero_copy_only=False)
        return [r.tobytes() for r in flat.reshape(len(column), column.type.list_size)]
    return [_frozen(v) for v in column.to_pylist()]


def _frozen(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_frozen(v) for v in value)
    return value


def _named_nodes(rows: pa.Table, table: str) -> set[int]:
    return {int(n) for c in NODE_COLUMNS.get(table, ()) for n in rows.column(c).to_pylist()}


def _same_nav_graph(old: dict[str, pa.Table], new: dict[str, pa.Table]) -> bool:
    """Whether a part's changes leave the nav graph as it was: no nav node or non-`contains`
    edge changed, and no label, interaction cost or movability score of an object a nav node
    names (what the graph reads of objects; any changed object's if no nav node was loaded)."""
    def nav_edges(t: pa.Table) -> pa.Table:
        return t.filter(pc.not_equal(t.column("kind"), "contains"))
    for table, pick in (("navnodes", None), ("edges", nav_edges)):
        if table in new:
            before, after = old[table].drop_columns(["_rid"]), new[table]
            if pick is not None:
                before, after = pick(before), pick(after)
            if _diff(before.select(after.column_names), after) != ([], []):
                return False
    cols = ["object_id", "label", "interaction_cost", "movability_score"]
    before, after = old["objects"].select(cols), new["objects"].select(cols)
    if "navnodes" in old:    # it holds the interactive nodes of every object an op names
        refs = pa.array(sorted({o for t in (old["navnodes"], new["navnodes"])
                                for o in t.column("object_id").drop_null().to_pylist()}),
                        pa.int64())
        before, after = (t.filter(pc.is_in(t.column("object_id"), value_set=refs))
                         for t in (before, after))
    return _diff(before, after) == ([], [])


def _vector_rows(sid: int, version: int, s, vec: np.ndarray, nodes: dict,
                 text_of: dict[int, tuple[str, str]]) -> pa.Table:
    """The open vector rows of one validated embedding set for scene `sid` from `version` on,
    in `herodb.vectors.row_schema` (what `VectorIndex.append` takes)."""
    from herodb.vectors import row_schema
    ids = np.asarray(s.node_ids, dtype=np.int64).reshape(-1)
    info = [nodes[int(i)] for i in ids]
    return pa.Table.from_arrays([
        pa.array(np.full(ids.size, sid), pa.int64()),
        pa.array(np.full(ids.size, version), pa.int64()),
        pa.array([x[0] for x in info], pa.string()),
        pa.array(ids, pa.int64()),
        pa.array([x[1] for x in info], pa.int64()),
        pa.array([x[2] for x in info], pa.int64()),
        pa.array([text_of.get(int(i), ("", ""))[0] for i in ids], pa.string()),
        pa.array([text_of.get(int(i), ("", ""))[1] for i in ids], pa.string()),
        pa.FixedSizeListArray.from_arrays(pa.array(vec.reshape(-1), pa.float32()),
                                          vec.shape[1]),
        pa.array(np.full(ids.size, OPEN), pa.int64()),
    ], schema=row_schema(vec.shape[1]))


def _vector_changes(old: dict[str, pa.Table], new: dict[str, pa.Table], new_text: set[int]
                    ) -> set[int]:
    """Nodes of a part whose vector rows can differ: added, removed, relabelled, or with a
    new layer, floor, room, label or text (the rest of a vector row is the vector itself)."""
    before = {i: (*v, _node_texts(old).get(i)) for i, v in node_layers(old).items()}
    after = {i: (*v, _node_texts(new).get(i)) for i, v in node_layers(new).items()}
    return new_text | {i for i in before.keys() | after.keys()
                         if before.get(i) != after.get(i)}


def _node_texts(tables: dict[str, pa.Table]) -> dict[int, tuple[str, str]]:
    """node id -> (label, label + caption) for full-text search."""
    out: dict[int, tuple[str, str]] = {}
    for table, idc in (("rooms", "room_id"), ("objects", "object_id")):
        if table not in tables:
            continue
        t = tables[table]
        for i, label, caption in zip(t.column(idc).to_pylist(), t.column("label").to_pylist(),
                                     t.column("caption").to_pylist()):
            label = label or ""
            out[i] = (label, " ".join(x for x in (label, caption) if x))
    return out


def open(path: str | Path, read_only: bool = False) -> Database:  # noqa: A001 - herodb.open
    """Open (creating if missing, unless read_only) the HeroDB database directory at `path`."""
    return Database(path, read_only)
