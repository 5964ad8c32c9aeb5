"""LanceDB vector index: one table per embedding space (model id + dimension).

Rows are keyed by (scene_id, version, layer, node_id) and carry floor/room ids for filtering
and a `text` column (label + caption) for full-text search. Like the DuckDB tables, a row is
valid for the versions `[version, to_version)` (`OPEN`: still current), so a new scene version
adds rows only for the nodes whose vector row changed and closes their previous rows. The DuckDB
store owns visibility: it writes and closes vector rows before committing a scene version (a
close only ever names the uncommitted new version, so no committed version's rows change) and
calls `retain` on open, so rows of crashed writes are purged and rows they closed reopened;
every query is pinned to one committed (scene_id, version).

A small update does not close the rows it replaces here: it records the closes with its version
in DuckDB (in its version row), and every read of (scene, version v) excludes the rows that
`closed_rows` (set by the store) says are closed at or before v; the store later writes them
into `to_version` in a batch (`fold_closes`), which changes no read's result.

Filters are built with `lancedb.expr` (typed column/literal nodes), never by formatting
caller strings into SQL: ids are checked to be integers and layers to be one of `LAYERS`.

Search is exact (flat cosine over the prefiltered rows) until a table holds `ann_min_rows`
rows; `optimize()` then trains an IVF-SQ index (k-means partitions, 8-bit scalar-quantised
vectors), queries probe `NPROBES` partitions and re-rank `REFINE_FACTOR * k` candidates by exact
distance, so returned scores stay exact cosine similarities. Filters (scene, version range,
layer...) are applied exactly whichever way the candidates are found.
"""
from __future__ import annotations

import functools
import hashlib
import operator
from dataclasses import dataclass
import re
import threading
import time
import warnings
import weakref
from collections.abc import Callable, Iterable, Sequence
from typing import Any
from contextlib import contextmanager
from datetime import timedelta
from pathlib import Path

import lancedb
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from lancedb.expr import Expr, col, lit
from lancedb.index import FTS, BTree, Bitmap, IvfSq
from lancedb.query import MatchQuery
from lancedb.rerankers import RRFReranker

from herodb.errors import InvalidArgument, NotFound
from herodb.model import SEARCH_LAYERS as LAYERS
from herodb.schema import OPEN

# Exact search below this many rows per table; IVF-SQ at and above. Measured with
# bench/vector_search.py (200k x 384-d over 1,000 scenes, clustered like embeddings of the same
# objects across buildings, loaded 2-core box): index built in ~15-25 s, cross-scene top-10
# p50 a few ms at recall@10 ~1.0 against exact search (docs/scale.md has the table). IVF-PQ
# took 76 s to train at that size for no better recall; HNSW on IVF was slower to query. On
# uniformly random vectors (no neighbourhoods) no setting that stays fast reaches 0.95.
ANN_MIN_ROWS = 100_000
# A scene version with at most this many rows in a space is searched in memory: its matrix is
# read once (a committed version never changes) and a query is one matrix-vector product,
# where a LanceDB call on a tiny prefiltered table costs milliseconds.
EXACT_MAX_ROWS = 50_000
ROWS_PER_PARTITION = 800
KMEANS_ITERATIONS = 20
NPROBES = 20
REFINE_FACTOR = 5
MAX_K = 10_000

_META_MODEL = b"herodb.model_id"
_META_DIM = b"herodb.dim"
_RESULT_COLUMNS = ["node_id", "layer", "floor_id", "room_id", "label"]
_BTREE_COLUMNS = ("node_id", "floor_id", "room_id", "to_version")
_BITMAP_COLUMNS = ("scene_id", "version", "layer")
_FOLD_BATCH = 64        # closes written per LanceDB update by `fold_closes`

# A closed row not yet written into `to_version`: (scene_id, layer, node_id, version it is
# from, version it is closed at).
ClosedRow = tuple[int, str, int, int, int]
# (model_id, scene_id or None for all, version or None for any): the closed rows of a space
# that `to_version` does not say yet, closed at or before `version`.
ClosedRows = Callable[[str, int | None, int | None], Sequence[ClosedRow]]


def row_schema(dim: int) -> pa.Schema:
    """The Arrow schema `add` expects (extra columns are refused, int widths are cast)."""
    return pa.schema([
        pa.field("scene_id", pa.int64(), nullable=False),
        pa.field("version", pa.int64(), nullable=False),
        pa.field("layer", pa.string(), nullable=False),
        pa.field("node_id", pa.int64(), nullable=False),
        pa.field("floor_id", pa.int64()),
        pa.field("room_id", pa.int64()),
        pa.field("label", pa.string(), nullable=False),
        pa.field("text", pa.string(), nullable=False),
        pa.field("vector", pa.list_(pa.float32(), dim), nullable=False),
        pa.field("to_version", pa.int64(), nullable=False),
    ])


def table_name(model_id: str, dim: int) -> str:
    """A filesystem-safe, collision-resistant table name for one embedding space."""
    slug = re.sub(r"[^a-z0-9]+", "_", model_id.lower()).strip("_")[:40] or "space"
    digest = hashlib.sha1(f"{model_id}\0{dim}".encode()).hexdigest()[:10]
    return f"{slug}_d{dim}_{digest}"


def _as_int(value: object, field: str) -> int:
    if isinstance(value, bool):
        raise InvalidArgument(f"expected an integer, got {value!r}", field=field)
    try:
        return operator.index(value)
    except TypeError:
        raise InvalidArgument(f"expected an integer, got {value!r}", field=field) from None


def _as_layer(value: object) -> str:
    if value not in LAYERS:
        raise InvalidArgument(f"unknown layer {value!r}; expected one of {', '.join(LAYERS)}",
                              field="layer")
    return str(value)


def _as_k(k: object) -> int:
    k = _as_int(k, "k")
    if not 1 <= k <= MAX_K:
        raise InvalidArgument(f"k must be in 1..{MAX_K}, got {k}", field="k")
    return k


def _query_vector(vector: object) -> np.ndarray:
    v = np.asarray(vector, dtype=np.float32)
    if v.ndim != 1 or v.size == 0:
        raise InvalidArgument(f"expected a 1-d vector, got shape {v.shape}", field="vector")
    if not np.isfinite(v).all():
        raise InvalidArgument("query vector has NaN or infinite entries", field="vector")
    norm = float(np.linalg.norm(v))
    if norm == 0.0:
        raise InvalidArgument("query vector is all zeros", field="vector")
    return v / norm


def _row_is(closed: ClosedRow) -> Expr:
    """The one row a ClosedRow names (rows are keyed by scene, version, layer, node id)."""
    sid, layer, node_id, from_version, _ = closed
    return ((col("scene_id") == lit(int(sid))) & (col("node_id") == lit(int(node_id)))
            & (col("version") == lit(int(from_version))) & (col("layer") == lit(_as_layer(layer))))


def _none_of(closed: Sequence[ClosedRow]) -> Expr:
    """No row that one of `closed` names."""
    return ~_any([_row_is(c) for c in closed])


def _filter(scene_id: int, version: int, layer: str | None, floor_id: int | None,
            room_id: int | None, node_ids: Iterable[int] | None,
            closed: Sequence[ClosedRow] = ()) -> Expr:
    version = _as_int(version, "version")
    expr = ((col("scene_id") == lit(_as_int(scene_id, "scene_id")))
            & (col("version") <= lit(version)) & (col("to_version") > lit(version)))
    if closed:
        expr = expr & _none_of(closed)
    if layer is not None:
        expr = expr & (col("layer") == lit(_as_layer(layer)))
    if floor_id is not None:
        expr = expr & (col("floor_id") == lit(_as_int(floor_id, "floor_id")))
    if room_id is not None:
        expr = expr & (col("room_id") == lit(_as_int(room_id, "room_id")))
    if node_ids is not None:
        ids = sorted({_as_int(n, "node_ids") for n in node_ids})
        if not ids:
            return expr & lit(False)
        expr = expr & col("node_id").isin([lit(n) for n in ids])
    return expr


def _result(table: pa.Table, score: pa.Array) -> pa.Table:
    out = table.select(_RESULT_COLUMNS).append_column("score", pc.cast(score, pa.float32()))
    return out.sort_by([("score", "descending"), ("node_id", "ascending")])


def _empty_result() -> pa.Table:
    return row_schema(1).empty_table().select(_RESULT_COLUMNS).append_column(
        "score", pa.array([], pa.float32()))


@dataclass(frozen=True)
class VersionMatrix:
    """One scene version's rows of one space, in memory, for exact search."""

    node_id: np.ndarray        # int64
    layer: np.ndarray          # object (str)
    floor_id: np.ndarray       # float64, NaN for none (ids are far below 2^53)
    room_id: np.ndarray        # float64, NaN for none
    label: np.ndarray          # object (str)
    unit: np.ndarray           # float32 (n, dim), rows of unit length

    @classmethod
    def of(cls, rows: pa.Table) -> "VersionMatrix":
        vec = pc.list_flatten(rows["vector"]).to_numpy(zero_copy_only=False).astype(np.float32)
        vec = vec.reshape(rows.num_rows, -1)
        vec /= np.linalg.norm(vec, axis=1, keepdims=True)

        def ids(name: str) -> np.ndarray:
            return np.asarray(rows[name].to_numpy(zero_copy_only=False), np.float64)

        return cls(rows["node_id"].to_numpy(), np.asarray(rows["layer"].to_pylist(), object),
                   ids("floor_id"), ids("room_id"),
                   np.asarray(rows["label"].to_pylist(), object), vec)

    def search(self, vector: Sequence[float] | np.ndarray, *, k: int = 10,
               layer: str | None = None, floor_id: int | None = None,
               room_id: int | None = None, node_ids: Iterable[int] | None = None) -> pa.Table:
        """What `VectorIndex.search` returns for this version (exact cosine scores)."""
        v, k = _query_vector(vector), _as_k(k)
        if v.size != self.unit.shape[1]:
            raise InvalidArgument(f"expected {self.unit.shape[1]} values, got {v.size}",
                                  field="vector")
        keep = np.ones(len(self.node_id), bool)
        if layer is not None:
            keep &= self.layer == _as_layer(layer)
        if floor_id is not None:
            keep &= self.floor_id == _as_int(floor_id, "floor_id")
        if room_id is not None:
            keep &= self.room_id == _as_int(room_id, "room_id")
        if node_ids is not None:
            wanted = np.fromiter((_as_int(i, "node_ids") for i in node_ids), np.int64)
            keep &= np.isin(self.node_id, wanted)
        rows = np.flatnonzero(keep)
        scores = self.unit[rows] @ v
        if len(rows) > k:   # the k best, ties broken by node id as `_result` sorts
            cut = np.partition(scores, len(scores) - k)[len(scores) - k]
            top = scores >= cut
            rows, scores = rows[top], scores[top]
        order = np.lexsort((self.node_id[rows], -scores))[:k]
        rows, scores = rows[order], scores[order]

        def ids(values: np.ndarray) -> pa.Array:     # NaN: none (no compute cast per call)
            missing = np.isnan(values)
            return pa.array(np.where(missing, 0, values).astype(np.int64), pa.int64(),
                            mask=missing)

        return pa.table({"node_id": pa.array(self.node_id[rows], pa.int64()),
                         "layer": pa.array(self.layer[rows].tolist(), pa.string()),
                         "floor_id": ids(self.floor_id[rows]),
                         "room_id": ids(self.room_id[rows]),
                         "label": pa.array(self.label[rows].tolist(), pa.string()),
                         "score": pa.array(scores, pa.float32())})


class _Appender:
    """The handles appends go through, one per table, shared by every index on a vector
    directory in this process. Unlike the read handles they do not look for a newer table
    version before each write (that look is ~0.6 ms of a one-row add's ~3): this process is the
    directory's only writer while it holds the store (DuckDB's file lock), and every other
    write in the process (`stale`: each LanceDB write of `VectorIndex` but `append`) makes each
    handle check out the latest version before its next append. A new index drops the handles
    (`reset`): another process may have written, or the directory been made anew, since.
    (An append from a stale handle would still land right, as Lance rebases an append onto
    the versions committed since, after a failed first try; checking out spares that.)"""

    def __init__(self, root: Path) -> None:
        self._root = root
        self._db: lancedb.DBConnection | None = None
        self._tables: dict[str, tuple[lancedb.table.Table, int]] = {}  # name -> (handle, gen)
        self._generation = 0
        self._lock = threading.Lock()

    def stale(self) -> None:
        with self._lock:
            self._generation += 1

    def reset(self) -> None:
        with self._lock:
            self._db, self._tables = None, {}

    def add(self, name: str, rows: pa.Table) -> None:
        with self._lock:
            if self._db is None:
                self._db = lancedb.connect(self._root)      # no read consistency checks
            table, seen = self._tables.get(name) or (self._db.open_table(name),
                                                     self._generation)
            if seen != self._generation:
                table.checkout_latest()
            try:
                table.add(rows)
            except BaseException:
                self._tables.pop(name, None)    # a failed add may leave the handle anywhere
                raise
            self._tables[name] = (table, self._generation)


def _stales_appends(write: Callable) -> Callable:
    """`write` changes tables other than by `append`: the appenders check out afresh."""
    @functools.wraps(write)
    def wrapped(self: "VectorIndex", *args: Any, **kwargs: Any) -> Any:
        try:
            return write(self, *args, **kwargs)
        finally:
            self._appender.stale()
    return wrapped


# held by the indexes on each directory: gone (with its handles) when the last one is
_APPENDERS: weakref.WeakValueDictionary[str, _Appender] = weakref.WeakValueDictionary()
_APPENDERS_GUARD = threading.Lock()


def _appender(root: Path) -> _Appender:
    key = str(root.resolve())
    with _APPENDERS_GUARD:
        appender = _APPENDERS.get(key)
        if appender is None:
            appender = _APPENDERS[key] = _Appender(root)
        return appender


class VectorIndex:
    """The vector/text index of one HeroDB database, stored under `root` (`<db>/vectors/`)."""

    def __init__(self, root: Path, *, ann_min_rows: int = ANN_MIN_ROWS) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.ann_min_rows = ann_min_rows
        # Check for commits by other processes on every read: the store may be written by
        # a CLI process while a server process searches.
        self._db = lancedb.connect(self.root, read_consistency_interval=timedelta(0))
        self._tables: dict[str, lancedb.table.Table] = {}
        self._models: dict[str, tuple[int, str]] = {}  # model_id -> (dim, table name)
        self._large_seen: dict[str, bool | float] = {}  # table -> True, or when found small
        self._lock = threading.Lock()
        self._prune_lock = _prune_lock(self.root)
        self._appender = _appender(self.root)
        self._appender.reset()      # another process may have written since this one did
        # the store's deferred closes (none for a bare index)
        self.closed_rows: ClosedRows = lambda model_id, scene_id, version: ()

    # ---- spaces -------------------------------------------------------------------------

    def spaces(self) -> list[dict]:
        """One entry per embedding space: model_id, dim, table (name) and rows (count)."""
        self._refresh_models()
        return [{"model_id": model_id, "dim": dim, "table": name,
                 "rows": self._open(name).count_rows()}
                for model_id, (dim, name) in sorted(self._models.items())]

    def dims(self) -> dict[str, int]:
        """model_id -> dim of every embedding space (no row counts: those cost a LanceDB
        call per space)."""
        self._refresh_models()
        return {model_id: dim for model_id, (dim, _) in sorted(self._models.items())}

    def _refresh_models(self) -> None:
        """Re-read which model_id each table holds (tables made by other processes too)."""
        for name in self._db.list_tables().tables:
            meta = self._open(name).schema.metadata or {}
            if _META_MODEL in meta:  # else not a HeroDB space table
                self._models[meta[_META_MODEL].decode()] = (int(meta[_META_DIM]), name)

    def _open(self, name: str):
        with self._lock:
            if name not in self._tables:
                self._tables[name] = self._db.open_table(name)
            return self._tables[name]

    def _dim_of(self, model_id: str) -> int | None:
        if model_id not in self._models:
            self._refresh_models()
        return self._models.get(model_id, (None, None))[0]

    def _space(self, model_id: str, dim: int | None = None):
        """The table of `model_id`: NotFound if there is none, InvalidArgument naming
        `vector` if `dim` is given and differs from the space's."""
        known = self._dim_of(model_id)
        if known is None:
            raise NotFound(f"no embedding space {model_id!r}")
        if dim is not None and dim != known:
            raise InvalidArgument(f"embedding space {model_id!r} has dimension {known}, got "
                                  f"{dim} values", field="vector")
        return self._open(self._models[model_id][1])

    # ---- writes -------------------------------------------------------------------------

    def add(self, model_id: str, dim: int, rows: pa.Table) -> int:
        """Validate `rows` against `row_schema(dim)` and append them; returns rows added.
        The space's table is created on first use."""
        if not isinstance(model_id, str) or not model_id:
            raise InvalidArgument("model_id must be a non-empty string", field="model_id")
        dim = _as_int(dim, "dim")
        if dim < 1:
            raise InvalidArgument(f"dim must be positive, got {dim}", field="dim")
        self._check_dim(model_id, dim)
        return self.append(model_id, dim, self._validate(rows, dim))

    def append(self, model_id: str, dim: int, rows: pa.Table) -> int:
        """Append rows that are already exactly `row_schema(dim)` (the store's own, built from
        embeddings `herodb.validate.validate_embeddings` checked: not checked again row by
        row); returns rows added. The space's table is created on first use."""
        if not rows.schema.equals(row_schema(dim)):
            raise InvalidArgument(f"rows of {model_id!r} are not the vector row schema: "
                                  f"{rows.schema}")
        self._check_dim(model_id, dim)
        if rows.num_rows == 0:
            return 0
        name = table_name(model_id, dim)
        schema = row_schema(dim).with_metadata({_META_MODEL: model_id.encode(),
                                                _META_DIM: str(dim).encode()})
        with self._lock:
            if name not in self._tables:
                self._tables[name] = self._db.create_table(name, schema=schema, exist_ok=True)
                self._models[model_id] = (dim, name)
        self._appender.add(name, rows)
        return rows.num_rows

    def _check_dim(self, model_id: str, dim: int) -> None:
        known = self._dim_of(model_id)
        if known is not None and known != dim:
            raise InvalidArgument(f"embedding space {model_id!r} has dimension {known}, got "
                                  f"{dim}", field="vector")

    def _validate(self, rows: pa.Table, dim: int) -> pa.Table:
        if not isinstance(rows, pa.Table):
            raise InvalidArgument(f"rows must be a pyarrow.Table, got {type(rows).__name__}")
        schema = row_schema(dim)
        extra = set(rows.column_names) - set(schema.names)
        if extra:
            raise InvalidArgument(f"unexpected columns {sorted(extra)}", field=sorted(extra)[0])
        columns = []
        for field in schema:
            if field.name not in rows.column_names:
                if field.nullable:
                    columns.append(pa.nulls(rows.num_rows, field.type))
                    continue
                if field.name == "text" and "label" in rows.column_names:
                    columns.append(columns[schema.names.index("label")])  # label alone
                    continue
                if field.name == "to_version":
                    columns.append(pa.array(np.full(rows.num_rows, OPEN), pa.int64()))
                    continue
                raise InvalidArgument("missing column", field=field.name)
            columns.append(self._column(rows[field.name], field, dim))
        data = pa.table(columns, schema=schema)
        bad = pc.invert(pc.is_in(data["layer"], value_set=pa.array(LAYERS)))
        if pc.any(bad).as_py():
            row = pc.index(bad, True).as_py()
            _as_layer(data["layer"][row].as_py())
        return data

    @staticmethod
    def _column(column: pa.ChunkedArray, field: pa.Field, dim: int) -> pa.ChunkedArray:
        if not field.nullable and column.null_count:
            row = pc.index(pc.is_null(column), True).as_py()
            raise InvalidArgument("null value", row=row, field=field.name)
        if field.name != "vector":
            try:
                return column.cast(field.type)
            except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as e:
                raise InvalidArgument(f"cannot read {column.type} as {field.type}: {e}",
                                      field=field.name) from None
        if not (pa.types.is_list(column.type) or pa.types.is_large_list(column.type)
                or pa.types.is_fixed_size_list(column.type)):
            raise InvalidArgument(f"expected a list of floats, got {column.type}",
                                  field="vector")
        lengths = pc.list_value_length(column).to_numpy(zero_copy_only=False)
        wrong = np.flatnonzero(lengths != dim)
        if wrong.size:
            raise InvalidArgument(f"expected {dim} values, got {lengths[wrong[0]]}",
                                  row=int(wrong[0]), field="vector")
        flat = pc.list_flatten(column).to_numpy(zero_copy_only=False).astype(np.float32)
        matrix = flat.reshape(-1, dim)
        finite = np.isfinite(matrix).all(axis=1)
        if not finite.all():
            raise InvalidArgument("NaN or infinite value", row=int(np.argmin(finite)),
                                  field="vector")
        norms = np.linalg.norm(matrix, axis=1)
        if (norms == 0).any():
            raise InvalidArgument("all-zero vector has no direction", row=int(np.argmin(norms)),
                                  field="vector")
        # Stored as given (cosine ignores the norm), so exported vectors round-trip bit-exact.
        return pa.chunked_array([pa.FixedSizeListArray.from_arrays(pa.array(flat), dim)])

    @_stales_appends
    def close(self, model_id: str, scene_id: int, version: int, node_ids: Iterable[int] | None
              ) -> None:
        """End the open rows of a scene in one space (of `node_ids`, or all) at `version`."""
        expr = ((col("scene_id") == lit(_as_int(scene_id, "scene_id")))
                & (col("to_version") == lit(OPEN)))
        if node_ids is not None:
            ids = sorted({_as_int(n, "node_ids") for n in node_ids})
            if not ids:
                return
            expr = expr & col("node_id").isin([lit(n) for n in ids])
        self._space(model_id).update(where=expr.to_sql(),
                                     values={"to_version": _as_int(version, "version")})

    def open_rows(self, model_id: str, scene_id: int, node_ids: Iterable[int] | None = None
                  ) -> pa.Table:
        """The open rows of a scene in one space (what the next version starts from), of
        `node_ids` only if given."""
        sid = _as_int(scene_id, "scene_id")
        expr = (col("scene_id") == lit(sid)) & (col("to_version") == lit(OPEN))
        closed = self.closed_rows(model_id, sid, None)
        if closed:
            expr = expr & _none_of(closed)
        if node_ids is not None:
            ids = sorted({_as_int(n, "node_ids") for n in node_ids})
            expr = expr & (col("node_id").isin([lit(n) for n in ids]) if ids else lit(False))
        with self._prune_lock.shared():
            return self._space(model_id).search().where(expr).select(
                row_schema(1).names).to_arrow()

    def _closed(self, model_id: str, scene_id: object, version: object) -> Sequence[ClosedRow]:
        return self.closed_rows(model_id, _as_int(scene_id, "scene_id"),
                                _as_int(version, "version"))

    @_stales_appends
    def fold_closes(self, model_id: str, closed: Sequence[ClosedRow]) -> None:
        """Write deferred closes into `to_version` (idempotent: each names one row and the
        version it closes at), a batch of them per LanceDB update."""
        table = self._space(model_id)
        for at in range(0, len(closed), _FOLD_BATCH):
            batch = closed[at:at + _FOLD_BATCH]
            # Lance's SQL has no CASE: OPEN less (OPEN - closed at) where the row is the one
            # a close names (each row is at most one), as a balanced sum of 0/1 terms
            drop = _sql_sum([f"CAST(({_row_is(c).to_sql()}) AS BIGINT) * {OPEN - int(c[4])}"
                             for c in batch])
            table.update(where=_any([_row_is(c) for c in batch]).to_sql(),
                         values_sql={"to_version": f"least(to_version, {OPEN} - {drop})"})

    def delete(self, scene_id: int) -> int:
        """Delete every row of a scene and reclaim the disk space; returns rows deleted."""
        return self._delete_where(col("scene_id") == lit(_as_int(scene_id, "scene_id")))

    def abandon(self, scene_id: int, version: int) -> None:
        """Undo an uncommitted write of `version`: drop its rows, reopen the rows it closed."""
        sid, version = _as_int(scene_id, "scene_id"), _as_int(version, "version")
        self._delete_where((col("scene_id") == lit(sid)) & (col("version") >= lit(version)))
        self._reopen((col("scene_id") == lit(sid)) & (col("to_version") >= lit(version))
                     & (col("to_version") < lit(OPEN)))

    @_stales_appends
    def _reopen(self, expr: Expr) -> None:
        for space in self.spaces():
            table = self._open(space["table"])
            if table.count_rows(expr.to_sql()):
                table.update(where=expr.to_sql(), values={"to_version": OPEN})

    @_stales_appends
    def retain(self, last_versions: dict[int, int]) -> int:
        """Purge what writes that never committed left (`last_versions`: scene_id -> its
        newest committed version): rows of unknown scenes or newer versions are deleted, rows
        closed by a newer version reopened; returns rows deleted. One scan of the three range
        columns finds them, so opening a store of many scenes writes nothing when there is
        nothing to repair."""
        deleted = 0
        for space in self.spaces():
            table = self._open(space["table"])
            with self._prune_lock.shared():
                ranges = table.search().select(["scene_id", "version", "to_version"]).to_arrow()
            sids = ranges["scene_id"].to_numpy()
            last = np.array([last_versions.get(int(s), -1) for s in sids], np.int64)
            version, to_version = ranges["version"].to_numpy(), ranges["to_version"].to_numpy()
            stale = np.unique(sids[version > last])
            closed = np.unique(sids[(to_version > last) & (to_version < OPEN)
                                    & (version <= last)])
            for sid in stale.tolist():
                expr = col("scene_id") == lit(sid)
                if sid in last_versions:
                    expr = expr & (col("version") > lit(int(last_versions[sid])))
                n = table.count_rows(expr.to_sql())
                table.delete(expr)
                deleted += n
            for sid in closed.tolist():
                table.update(where=((col("scene_id") == lit(sid))
                                    & (col("to_version") > lit(int(last_versions[sid])))
                                    & (col("to_version") < lit(OPEN))).to_sql(),
                             values={"to_version": OPEN})
            if stale.size:
                self._optimize_table(table)
        return deleted

    def collect(self, scene_id: int, committed: Sequence[int]) -> int:
        """Delete the rows of a scene that no version in `committed` reads; returns rows
        deleted."""
        sid = _as_int(scene_id, "scene_id")
        read = _any([(col("version") <= lit(hi)) & (col("to_version") > lit(lo))
                     for lo, hi in _runs(sorted(_as_int(v, "version") for v in committed))])
        return self._delete_where((col("scene_id") == lit(sid)) & ~read)

    @_stales_appends
    def upgrade(self, last_versions: dict[int, int]) -> None:
        """Schema 1 -> 2: tables without `to_version` held one full copy per version; each
        copy becomes valid for its own version, each scene's newest copy stays open."""
        for name in self._db.list_tables().tables:
            table = self._open(name)
            if _META_MODEL not in (table.schema.metadata or {}):
                continue
            if "to_version" not in table.schema.names:
                table.add_columns({"to_version": f"CAST({OPEN} AS BIGINT)"})
            # idempotent, so a crash before the store records the upgrade just repeats it
            newest = lit(False)
            for sid, last in sorted(last_versions.items()):
                newest = newest | ((col("scene_id") == lit(int(sid)))
                                   & (col("version") >= lit(int(last))))
            table.update(where=(~newest).to_sql(), values_sql={"to_version": "version + 1"})
        self._tables.clear()

    @_stales_appends
    def _delete_where(self, expr: Expr) -> int:
        deleted = 0
        for space in self.spaces():
            table = self._open(space["table"])
            n = table.count_rows(expr.to_sql())
            if n:
                table.delete(expr)
                self._optimize_table(table)
                deleted += n
        return deleted

    def optimize(self, max_fragments: int | None = None) -> None:
        """Compact small fragments, bring indexes up to date (creating them as the table
        grows) and drop old table versions so deleted rows free their disk space; with
        `max_fragments`, only tables that have more fragments than that (small updates
        leave one or two each: compacting after every one would cost more than the write)."""
        for space in self.spaces():
            table = self._open(space["table"])
            if max_fragments is None or table.stats()["fragment_stats"]["num_fragments"] > \
                    max_fragments:
                self._optimize_table(table)

    @_stales_appends
    def _optimize_table(self, table) -> None:
        self._ensure_indexes(table)
        # Old versions are pruned at once (no grace period) so deletes free disk space now.
        # In-process searches hold the shared side of `_prune_lock`, so none is reading a
        # file being removed; the store lets one process write a database at a time.
        with self._prune_lock.exclusive(), warnings.catch_warnings():
            warnings.filterwarnings("ignore", "optimize.cleanup_older_than=0", UserWarning)
            table.optimize(cleanup_older_than=timedelta(0))

    def _ensure_indexes(self, table) -> None:
        rows = table.count_rows()
        if rows == 0:
            return
        present = {c for index in table.list_indices() for c in index.columns}
        for column in _BITMAP_COLUMNS:
            if column not in present:
                table.create_index(column, config=Bitmap())
        for column in _BTREE_COLUMNS:
            if column not in present:
                table.create_index(column, config=BTree())
        if "text" not in present:
            table.create_index("text", config=FTS(with_position=False))
        if "vector" not in present and rows >= self.ann_min_rows:
            table.create_index("vector", config=IvfSq(
                distance_type="cosine", num_partitions=max(1, rows // ROWS_PER_PARTITION),
                max_iterations=KMEANS_ITERATIONS))

    # ---- queries ------------------------------------------------------------------------

    def search(self, model_id: str, vector: Sequence[float] | np.ndarray, *, scene_id: int,
               version: int, k: int = 10, layer: str | None = None,
               floor_id: int | None = None, room_id: int | None = None,
               node_ids: Iterable[int] | None = None) -> pa.Table:
        """Nearest rows of one scene version by cosine similarity (`score`, higher is better)."""
        v = _query_vector(vector)
        where = _filter(scene_id, version, layer, floor_id, room_id, node_ids,
                        self._closed(model_id, scene_id, version))
        table = self._space(model_id, v.size)
        k = _as_k(k)
        # nprobes and the refine factor only act once an index exists (a flat search is exact).
        query = (table.search(v).distance_type("cosine").where(where, prefilter=True)
                 .limit(k).nprobes(NPROBES).refine_factor(REFINE_FACTOR)
                 .select(_RESULT_COLUMNS + ["_distance"]))
        with self._prune_lock.shared():
            hits = query.to_arrow()
        return _result(hits, pc.subtract(1.0, hits["_distance"]))

    def version_matrix(self, model_id: str, *, scene_id: int, version: int
                       ) -> "VersionMatrix | None":
        """One scene version's rows of a space in memory for exact search, or None if it has
        more than EXACT_MAX_ROWS (then `search` it). The store caches it per committed
        version (which never changes)."""
        table = self._space(model_id)
        with self._prune_lock.shared():
            n = table.count_rows(_filter(scene_id, version, None, None, None, None,
                                         self._closed(model_id, scene_id, version)
                                         ).to_sql())
        if not 0 < n <= EXACT_MAX_ROWS:
            return None
        return VersionMatrix.of(self.rows(model_id, scene_id=scene_id, version=version))

    def _large(self, table) -> bool:
        """Whether `table` has reached `ann_min_rows` (so has, or soon will have, an ANN
        index); a row count costs a LanceDB call, so a "no" is re-checked every few seconds
        (only the speed of a search depends on it, never its result)."""
        checked = self._large_seen.get(table.name)
        if checked is True or (checked is not None and time.monotonic() - checked < 5.0):
            return checked is True
        large = table.count_rows() >= self.ann_min_rows
        self._large_seen[table.name] = True if large else time.monotonic()
        return large

    def text_search(self, model_id: str, query: str, *, scene_id: int, version: int,
                    k: int = 10, layer: str | None = None, floor_id: int | None = None,
                    room_id: int | None = None, node_ids: Iterable[int] | None = None
                    ) -> pa.Table:
        """BM25 full-text search over label + caption (`score` is the BM25 score)."""
        text = self._text(query)
        where = _filter(scene_id, version, layer, floor_id, room_id, node_ids,
                        self._closed(model_id, scene_id, version))
        table = self._space(model_id)
        k = _as_k(k)
        if not text:
            return _empty_result()
        query = (table.search(MatchQuery(text, "text"), query_type="fts")
                 .where(where, prefilter=True).limit(k).select(_RESULT_COLUMNS + ["_score"]))
        with self._prune_lock.shared():
            hits = query.to_arrow()
        return _result(hits, hits["_score"])

    def hybrid_search(self, model_id: str, vector: Sequence[float] | np.ndarray, query: str,
                      *, scene_id: int, version: int, k: int = 10, layer: str | None = None,
                      floor_id: int | None = None, room_id: int | None = None,
                      node_ids: Iterable[int] | None = None) -> pa.Table:
        """Vector and full-text results fused by reciprocal rank (`score` is the RRF score)."""
        text = self._text(query)
        if not text:
            return self.search(model_id, vector, scene_id=scene_id, version=version, k=k,
                               layer=layer, floor_id=floor_id, room_id=room_id,
                               node_ids=node_ids)
        v = _query_vector(vector)
        where = _filter(scene_id, version, layer, floor_id, room_id, node_ids,
                        self._closed(model_id, scene_id, version))
        table = self._space(model_id, v.size)
        k = _as_k(k)
        query = (table.search(query_type="hybrid").vector(v).text(MatchQuery(text, "text"))
                 .distance_type("cosine").where(where, prefilter=True).limit(k)
                 .nprobes(NPROBES).refine_factor(REFINE_FACTOR).rerank(RRFReranker())
                 .select(_RESULT_COLUMNS))
        with self._prune_lock.shared():
            hits = query.to_arrow()
        return _result(hits, hits["_relevance_score"])

    @staticmethod
    def _text(query: object) -> str:
        if not isinstance(query, str):
            raise InvalidArgument(f"expected a string, got {type(query).__name__}",
                                  field="query")
        return query.strip()

    def rows(self, model_id: str, *, scene_id: int, version: int) -> pa.Table:
        """All rows of one scene version in a space (every column), ordered by node_id."""
        where = _filter(scene_id, version, None, None, None, None,
                        self._closed(model_id, scene_id, version))
        table = self._space(model_id)
        with self._prune_lock.shared():
            data = table.search().where(where).select(row_schema(1).names).to_arrow()
        return data.sort_by("node_id")

    def stats(self, model_id: str) -> dict:
        """LanceDB's table statistics (bytes, rows, fragments) of one space."""
        return self._space(model_id).stats()

    def search_versions(self, model_id: str, vector: Sequence[float] | np.ndarray,
                        versions: dict[int, int], *, k: int = 10, layer: str | None = None,
                        all_scenes: bool = False) -> pa.Table:
        """Nearest rows over many scenes at once, each at its current version in `versions`
        (scene_id -> version); a `scene_id` column says whose each hit is. Rows still valid
        (`to_version` OPEN) are searched; rows of a version newer than the given one (a write
        in progress) are skipped, fetching more candidates until k remain (or none are left).
        `all_scenes`: `versions` holds every scene of the database (no scene filter needed)."""
        v = _query_vector(vector)
        k = _as_k(k)
        if not versions:
            return _empty_result().append_column("scene_id", pa.array([], pa.int64()))
        where = col("to_version") == lit(OPEN)
        if not all_scenes:      # a subset: filter in the index (all: no 1,000-term IN list)
            where = where & col("scene_id").isin([lit(_as_int(sid, "scene_id"))
                                                  for sid in sorted(versions)])
        if layer is not None:
            where = where & (col("layer") == lit(_as_layer(layer)))
        table = self._space(model_id, v.size)
        closed = {c[:4]: c[4] for c in self.closed_rows(model_id, None, None)
                  if int(c[0]) in versions}
        # With an ANN index, first the nearest candidates filtered afterwards (a prefilter over
        # the whole table costs as much as the ANN search itself); if fewer than k of them are
        # current (many closed rows, a small subset of scenes), prefiltered searches for more.
        prefilter = not self._large(table)
        limit = 2 * k if prefilter else 4 * k
        while True:
            query = (table.search(v).distance_type("cosine").where(where, prefilter=prefilter)
                     .limit(limit).nprobes(NPROBES).refine_factor(REFINE_FACTOR)
                     .select(_RESULT_COLUMNS + ["scene_id", "version", "_distance"]))
            with self._prune_lock.shared():
                hits = query.to_arrow()
            wanted = pa.array([versions.get(int(sid), -1)
                               for sid in hits["scene_id"].to_pylist()], pa.int64())
            current = hits.filter(pc.less_equal(pc.cast(hits["version"], pa.int64()), wanted))
            if closed:
                current = current.filter(pa.array([
                    closed.get((int(s), la, int(n), int(f)), OPEN) > versions[int(s)]
                    for s, la, n, f in zip(*(current[c].to_pylist() for c in (
                        "scene_id", "layer", "node_id", "version")))], pa.bool_()))
            if current.num_rows >= k or (prefilter and hits.num_rows < limit):
                break
            limit, prefilter = (limit * 4 if prefilter else 2 * k), True
        out = current.select(_RESULT_COLUMNS).append_column(
            "score", pc.cast(pc.subtract(1.0, current["_distance"]), pa.float32())
        ).append_column("scene_id", pc.cast(current["scene_id"], pa.int64()))
        order = [("score", "descending"), ("scene_id", "ascending"), ("node_id", "ascending")]
        return out.sort_by(order).slice(0, k)


class _SharedExclusiveLock:
    """Many holders of `shared()` or one of `exclusive()`; writers wait for readers."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._readers = 0
        self._writer = False

    @contextmanager
    def shared(self):
        with self._cond:
            self._cond.wait_for(lambda: not self._writer)
            self._readers += 1
        try:
            yield
        finally:
            with self._cond:
                self._readers -= 1
                self._cond.notify_all()

    @contextmanager
    def exclusive(self):
        with self._cond:
            self._cond.wait_for(lambda: not self._writer and self._readers == 0)
            self._writer = True
        try:
            yield
        finally:
            with self._cond:
                self._writer = False
                self._cond.notify_all()


_PRUNE_LOCKS: dict[str, _SharedExclusiveLock] = {}
_PRUNE_LOCKS_GUARD = threading.Lock()


def _prune_lock(root: Path) -> _SharedExclusiveLock:
    """One lock per vector directory in this process, so every handle on it sees the
    others' searches before pruning files."""
    with _PRUNE_LOCKS_GUARD:
        return _PRUNE_LOCKS.setdefault(str(root.resolve()), _SharedExclusiveLock())


def _any(terms: Sequence[Expr]) -> Expr:
    """`terms` OR-ed as a balanced tree: LanceDB's SQL parser refuses nesting past ~50."""
    if not terms:
        return lit(False)
    if len(terms) == 1:
        return terms[0]
    mid = len(terms) // 2
    return _any(terms[:mid]) | _any(terms[mid:])


def _sql_sum(terms: Sequence[str]) -> str:
    """SQL terms added as a balanced tree (the parser's nesting limit, as in `_any`)."""
    if len(terms) == 1:
        return f"({terms[0]})"
    mid = len(terms) // 2
    return f"({_sql_sum(terms[:mid])} + {_sql_sum(terms[mid:])})"


def _runs(values: Sequence[int]) -> list[tuple[int, int]]:
    """Sorted integers as maximal runs of consecutive values [(lo, hi), ...]."""
    runs: list[tuple[int, int]] = []
    for v in values:
        if runs and v == runs[-1][1] + 1:
            runs[-1] = (runs[-1][0], v)
        else:
            runs.append((v, v))
    return runs
