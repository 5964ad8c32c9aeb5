"""Run a compiled HQL query: resolve the scene, run CALL procedures, score similarity
candidates against the vector index, then the statement itself, read-only, as Arrow."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import dataclasses
import functools
import re
import threading
import time
import weakref
from collections import OrderedDict

import numpy as np
import pyarrow as pa

from herodb import sql as sqlguard
from herodb.errors import DeadlineExceeded, InvalidArgument, QueryError
from herodb.query import ast, memory
from herodb.query.compiler import (CallRequest, Compiled, SimRequest, compile_query,
                                   type_of)
from herodb.query.parser import parse
from herodb.query.schema import PROCEDURES

if TYPE_CHECKING:
    from herodb.scene import Scene
    from herodb.store import Database

SEARCH_BATCH = 10_000        # Scene.search returns at most this many rows per call
_GROUND_OPTIONS = ("k_rooms", "k_objects", "space")
_PARAM = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")


def compile_text(text: str, params: dict[str, Any] | None = None) -> Compiled:
    """Parse and compile without touching a database (the scene is bound at execution)."""
    params = _check_params(params or {})
    return _compile(parse(text), params, text)


class _Compiles:
    """Parsed trees per text and compiled statements per (text, parameter types), reused with
    new parameter values. Neither depends on a database (the scene and version are parameters
    bound at execution), and the compiler does not change the tree it reads."""

    def __init__(self, capacity: int = 512) -> None:
        self.capacity = capacity
        # key -> (tree, compiled or None, repr of the structural values it was compiled with)
        self._entries: OrderedDict[tuple, tuple[ast.Query, Compiled | None, dict]] = \
            OrderedDict()
        self._lock = threading.Lock()

    def get(self, text: str, params: dict[str, Any]) -> tuple[ast.Query, Compiled]:
        key = (text, tuple(sorted((k, type_of(v)) for k, v in params.items())))
        with self._lock:
            entry = self._entries.get(key)
            if entry is not None:
                self._entries.move_to_end(key)
        tree, compiled, shaped_by = entry if entry is not None else (parse(text), None, {})
        if compiled is not None and all(repr(params[k]) == v for k, v in shaped_by.items()):
            return tree, _rebound(compiled, params)
        compiled = _compile(tree, params, text)
        with self._lock:
            self._entries[key] = (tree, compiled,
                                  {k: repr(params[k]) for k in compiled.structural})
            while len(self._entries) > self.capacity:
                self._entries.popitem(last=False)
        return tree, compiled


def _rebound(compiled: Compiled, params: dict[str, Any]) -> Compiled:
    """`compiled` with the values of `params` in the slots of its value-only parameters."""
    bound = dict(compiled.params)
    for name, slots in compiled.slots.items():
        for slot in slots:
            bound[slot] = params[name]
    return dataclasses.replace(compiled, params=bound)


_COMPILES = _Compiles()
# per database handle: (its commit generation, {(scene name, version): (scene_id, version)})
_SCENE_KEYS: "weakref.WeakKeyDictionary[Database, tuple[int, dict]]" = \
    weakref.WeakKeyDictionary()
_SCENE_KEYS_LOCK = threading.Lock()


ENGINES = ("auto", "sql", "memory")


def result_key(db: "Database", text: str, params: dict[str, Any] | None = None
               ) -> tuple[int, int] | None:
    """(scene_id, version) of the one committed version a read query's rows are a function
    of, so that they can be kept with it; None where they depend on more (every scene's
    current version, procedures, similarity scores), the text writes or only explains. Raises
    what running the query would for a text that does not parse or a scene that does not
    exist."""
    from herodb.query.writes import is_write
    if is_write(text):
        return None
    params = _check_params(params or {})
    tree, compiled = _COMPILES.get(text, params)
    if tree.all_scenes or compiled.explain or compiled.calls or compiled.sims:
        return None
    return _resolved(db, *_scene_ref(tree, params))


def execute(db: "Database", text: str, params: dict[str, Any] | None = None, *,
            max_rows: int = sqlguard.DEFAULT_MAX_ROWS,
            timeout: float = sqlguard.DEFAULT_TIMEOUT, engine: str = "auto") -> pa.Table:
    """Run one HQL query (docs/hql.md) and return its rows. `timeout` bounds the whole query
    (procedures, similarity candidates and the statement together). `engine`: "auto" matches
    small pattern queries in memory (herodb.query.memory) and runs the rest as SQL; "sql"
    always runs the statement; "memory" refuses what the in-memory matcher does not answer."""
    deadline = time.monotonic() + timeout
    if engine not in ENGINES:
        raise InvalidArgument(f"engine is one of {', '.join(ENGINES)}, got {engine!r}",
                              field="engine")
    params = _check_params(params or {})
    tree, compiled = _COMPILES.get(text, params)
    if compiled.explain:
        return pa.table({"sql": pa.array([compiled.sql], pa.string())})
    if engine == "memory" and compiled.memory is None:
        raise InvalidArgument("this query is not answered in memory (OPTIONAL MATCH, WITH, "
                              "CALL, similarity() or an expression the matcher lacks); use "
                              "engine='sql' or 'auto'", field="engine")
    name, version = _scene_ref(tree, params)
    # USE SCENES *: the statement reads every scene's current version itself
    scene_id, version = (None, None) if tree.all_scenes else _resolved(db, name, version)
    cur = db.cursor()
    try:
        result = None
        if engine != "sql" and compiled.memory is not None and \
                compiled.memory.schema is not None:
            result = _in_memory(db, compiled, scene_id, version, params, max_rows, deadline,
                                engine == "memory")
        if result is None:
            result = _statement(db, cur, compiled, name, scene_id, version, max_rows,
                                deadline)
            if compiled.memory is not None and compiled.memory.schema is None:
                compiled.memory.schema = result.schema     # what every later run gives
                if engine == "memory":
                    result = _in_memory(db, compiled, scene_id, version, params, max_rows,
                                        deadline, True)
    finally:
        cur.close()
    return result.rename_columns(compiled.columns)


def _statement(db: "Database", cur, compiled: Compiled, name: str | None,
               scene_id: int | None, version: int | None, max_rows: int, deadline: float
               ) -> pa.Table:
    """The compiled statement's rows, after its procedures and similarity scores."""
    bound = dict(compiled.params, scene=scene_id, version=version)
    scene = db.scene(name, version) if compiled.calls or compiled.sims else None
    for call in compiled.calls:
        cur.register(call.table, _call(scene, call, deadline))
    for sim in compiled.sims:
        found = _run(cur, sim.candidates_sql, bound, max_rows, deadline)
        cur.register(sim.table, _similarity(scene, sim, found))
    return _run(cur, compiled.sql, bound, max_rows, deadline)


def _in_memory(db: "Database", compiled: Compiled, scene_id: int, version: int,
               params: dict[str, Any], max_rows: int, deadline: float, forced: bool
               ) -> pa.Table | None:
    """The in-memory plan's rows over the version's snapshot; None where the statement
    should answer instead (too much work or values past the matcher's semantics)."""
    snap = db.derived.get(scene_id, version, "hql", lambda: memory.Snapshot(
        functools.partial(_view_rows, db, scene_id, version)))
    try:
        return compiled.memory.run(snap, params, max_rows, deadline)
    except memory.Fallback:
        if forced:
            raise InvalidArgument("this query needs more work (or values) than the in-memory "
                                  "matcher takes; use engine='sql' or 'auto'",
                                  field="engine") from None
        return None


def _view_rows(db: "Database", scene_id: int, version: int, view: str, limit: int
               ) -> pa.Table | None:
    """One store view's rows of a version (`view` comes from herodb.query.schema); None when
    it has more than `limit`."""
    cur = db.cursor()
    try:
        rows = cur.sql(f"SELECT * EXCLUDE (scene_id, version) FROM store.{view} WHERE "
                       "scene_id = ? AND version = ? LIMIT ?",
                       params=[scene_id, version, limit + 1]).to_arrow_table()
    finally:
        cur.close()
    return None if rows.num_rows > limit else rows


def _compile(tree: ast.Query, params: dict[str, Any], text: str) -> Compiled:
    try:
        compiled = compile_query(tree, params, text)
    except RecursionError:   # a chain of thousands of operators
        raise QueryError("the query's expressions nest too deeply to compile; split it"
                         ) from None
    compiled.memory = memory.plan(tree, params, text)
    return compiled


def _run(cur, sql: str, params: dict[str, Any], max_rows: int, deadline: float) -> pa.Table:
    left = deadline - time.monotonic()
    if left <= 0:
        raise DeadlineExceeded("the query ran past its timeout")
    return sqlguard.run_read_only(cur, sql, max_rows=max_rows, timeout=left,
                                  params=_used(sql, params), trusted=True)


def _used(sql: str, params: dict[str, Any]) -> dict[str, Any]:
    """The parameters one statement refers to (DuckDB refuses extra ones)."""
    return {k: params[k] for k in set(_PARAM.findall(sql)) if k in params}


def _check_params(params: dict[str, Any]) -> dict[str, Any]:
    if not isinstance(params, dict) or not all(isinstance(k, str) for k in params):
        raise InvalidArgument("query parameters are a mapping of names to values",
                              field="params")
    return {k.lstrip("$"): _plain(v) for k, v in params.items()}


def _plain(v: Any) -> Any:
    """numpy scalars and arrays as Python values; everything else as given."""
    if isinstance(v, (np.generic, np.ndarray)):
        return v.tolist()
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    return v


def _scene_ref(tree: ast.Query, params: dict[str, Any]) -> tuple[str | None, int | None]:
    return (_value(tree.scene, params, str, "USE SCENE takes a scene name"),
            _value(tree.version, params, int, "VERSION takes an integer"))


def _resolved(db: "Database", name: str | None, version: int | None) -> tuple[int, int]:
    """(scene_id, version) of the query's scene, looked up again only after a commit through
    this database's handles (the current version can only change then)."""
    generation = db.generation           # read before the lookup: a commit in between leaves
    with _SCENE_KEYS_LOCK:               # the entry stale-marked
        known_gen, known = _SCENE_KEYS.get(db, (None, {}))
        if known_gen != generation:
            known_gen, known = generation, {}
            _SCENE_KEYS[db] = (generation, known)
        hit = known.get((name, version))
    if hit is not None:
        return hit
    cur = db.cursor()
    try:
        key = _scene_key(cur, name, version) or _full(db, name, version)
    finally:
        cur.close()
    with _SCENE_KEYS_LOCK:
        if len(known) < 4096:
            known[(name, version)] = key
    return key


def _scene_key(cur, name: str | None, version: int | None) -> tuple[int, int] | None:
    """(scene_id, version) of the named (or only) scene with cheap look-ups; None when that is
    not one committed version (then Database.scene says why)."""
    rows = cur.execute("SELECT scene_id, current_version FROM store.scenes WHERE ? IS NULL OR "
                       "name = ?", [name, name]).fetchall()
    if len(rows) != 1:
        return None
    sid, current = int(rows[0][0]), int(rows[0][1])
    if version is None or version == current:          # the current version is committed
        return sid, current
    ok = cur.execute("SELECT count(*) FROM store.scene_versions WHERE scene_id = ? AND "
                     "version = ? AND status = 'committed'", [sid, version]).fetchall()[0][0]
    return (sid, version) if ok else None


def _full(db: "Database", name: str | None, version: int | None) -> tuple[int, int]:
    scene = db.scene(name, version)
    return scene.scene_id, scene.version


def _value(e: ast.Expr | None, params: dict, typ: type, message: str) -> Any:
    if e is None:
        return None
    v = params.get(e.name) if isinstance(e, ast.Param) else e.value
    if isinstance(e, ast.Param) and e.name not in params:
        raise QueryError(f"parameter ${e.name} has no value", line=e.pos.line,
                         column=e.pos.column)
    if not isinstance(v, typ) or isinstance(v, bool):
        raise QueryError(f"{message}, got {v!r}", line=e.pos.line, column=e.pos.column)
    return v


# -- similarity -----------------------------------------------------------------------------
def _similarity(scene: "Scene", sim: SimRequest, found: pa.Table) -> pa.Table:
    """Scores of the candidate nodes (`found.node_id`) from the vector index."""
    ids = [int(i) for i in found.column("node_id").to_pylist() if i is not None]
    scores: dict[int, float] = {}
    for start in range(0, len(ids), SEARCH_BATCH):
        batch = ids[start:start + SEARCH_BATCH]
        if isinstance(sim.query, str):
            scores.update(scene.similarity(sim.query, batch, space=sim.space))
        else:
            hits = scene.search(vector=np.asarray(sim.query, np.float32), node_ids=batch,
                                k=len(batch), space=sim.space)
            scores.update(zip(hits.column("node_id").to_pylist(),
                              hits.column("score").to_pylist()))
    return pa.table({"node_id": pa.array(list(scores), pa.int64()),
                     "score": pa.array(list(scores.values()), pa.float64())})


# -- procedures -----------------------------------------------------------------------------
def _call(scene: "Scene", call: CallRequest, deadline: float) -> pa.Table:
    rows = _ground(scene, *call.args) if call.name == "ground" else \
        _path(scene, deadline, *call.args)
    columns = PROCEDURES[call.name][1]
    schema = pa.schema([(c, _ARROW[t] if c not in _LIST_TYPES else _LIST_TYPES[c])
                        for c, t in columns.items()])
    return pa.Table.from_pylist(rows, schema=schema)


def _options(value: Any, allowed: tuple[str, ...] | None, what: str) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise QueryError(f"the options of {what}() are a map {{name: value}}, got {value!r}")
    if allowed is not None:
        unknown = sorted(set(value) - set(allowed))
        if unknown:
            raise QueryError(f"unknown {what}() option(s) {unknown}; options: "
                             f"{', '.join(allowed)}")
    return value


def _ground(scene: "Scene", text: Any, options: Any = None) -> list[dict]:
    if not isinstance(text, str):
        raise QueryError(f"ground() takes an instruction text, got {text!r}")
    opts = _options(options, _GROUND_OPTIONS, "ground")
    result = scene.ground(text, **opts)
    rooms = {r.room_id: r for r in result.rooms}
    return [{"object_id": h.object_id, "room_id": h.room_id, "label": h.label,
             "centroid": list(h.centroid), "score": h.score, "object_score": h.object_score,
             "room_label": rooms[h.room_id].label if h.room_id in rooms else None,
             "room_score": rooms[h.room_id].score if h.room_id in rooms else None,
             "rank": i + 1} for i, h in enumerate(result.objects)]


def _path(scene: "Scene", deadline: float, start: Any, goal: Any, options: Any = None
          ) -> list[dict]:
    opts = dict(_options(options, None, "path"))
    if "deadline" in opts:
        raise QueryError("path() takes no deadline option; the query's timeout bounds it")
    opts["deadline"] = deadline
    if "forbidden_categories" in opts and isinstance(opts["forbidden_categories"], list):
        opts["forbidden_categories"] = set(opts["forbidden_categories"])
    if "interaction_costs" in opts and isinstance(opts["interaction_costs"], dict):
        try:
            opts["interaction_costs"] = {int(k): float(v)
                                         for k, v in opts["interaction_costs"].items()}
        except (TypeError, ValueError):
            raise QueryError("interaction_costs maps object ids to costs") from None
    r = scene.plan_path(start, goal, **opts)
    return [{"reachable": bool(r.reachable), "length": float(r.length), "cost": float(r.cost),
             "node_ids": [int(i) for i in r.node_ids],
             "waypoints": np.asarray(r.waypoints, np.float64).reshape(-1, 3).tolist(),
             "interactions": [{"object_id": int(i.object_id), "label": i.label,
                               "cost": float(i.cost), "node_id": int(i.node_id)}
                              for i in r.interactions],
             "moved": [int(i.object_id) for i in r.interactions],
             "n_interactions": len(r.interactions), "start_snap": float(r.start_snap),
             "goal_snap": float(r.goal_snap), "message": r.message}]


_ARROW = {"int": pa.int64(), "float": pa.float64(), "string": pa.string(), "bool": pa.bool_()}
_LIST_TYPES = {
    "centroid": pa.list_(pa.float64()), "node_ids": pa.list_(pa.int64()),
    "waypoints": pa.list_(pa.list_(pa.float64())), "moved": pa.list_(pa.int64()),
    "interactions": pa.list_(pa.struct([("object_id", pa.int64()), ("label", pa.string()),
                                        ("cost", pa.float64()), ("node_id", pa.int64())])),
}
