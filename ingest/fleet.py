"""Many captures into one database: a manifest, built on Ray workers (or in-process), committed
by one writer.

    run_manifest(db, read_manifest("fleet.csv"), ray_address="local", workers=2)

Each capture is built up to a `SceneGraph` plus embeddings where it runs (`build_payload`) and
comes back as Arrow tables; the driver commits the payloads in completion order with
`Database.write_scene`, so the database keeps its single writer. A capture whose build raises
an unexpected error, or whose worker process dies, is tried again up to `retries` times; an
input error (a HeroDBError: bad path, bad config) is reported at once. Every committed version
records a fingerprint of its source and configuration (`stats["fleet"]`); a capture whose
scene's current version has the same fingerprint is skipped, so re-running a manifest only
builds what is new or changed.
"""
from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import os
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator

import pyarrow as pa

from herodb.embed.registry import DEFAULT_TEXT_EMBEDDER
from herodb.errors import HeroDBError, InvalidArgument
from ingest.config import IngestConfig, load_config
from ingest.fleet_texts import DriverTexts

COLUMNS = ("path", "scene", "source_format")
FINGERPRINT_VERSION = 1


@dataclass
class Capture:
    """One manifest row: where the capture is, the scene it becomes, its config overrides."""

    path: str                       # a filesystem path (absolute) or a `synthetic:...` spec
    scene: str
    source_format: str | None = None
    overrides: list[str] = field(default_factory=list)   # "stage.param=value"
    row: int = 0                    # 1-based data row in the manifest, for messages

    def config(self) -> IngestConfig:
        return load_config(overrides=self.overrides)


@dataclass
class Outcome:
    scene: str
    status: str                     # committed | skipped | failed
    version: int | None = None
    attempts: int = 0
    build_s: float = 0.0            # on the worker
    build_cpu_s: float = 0.0        # the worker process's CPU seconds (all threads) for it
    commit_s: float = 0.0           # on the driver
    error: str | None = None
    worker: str = ""                # host:pid that built it
    started_at: float = 0.0         # epoch seconds: the build's start and end on the worker
    finished_at: float = 0.0
    import_s: float = 0.0           # of the build: importing the ingest stack (a fresh process)
    text_wait_s: float = 0.0        # of the build: waiting for the run's text embedder
    stage_cpu_s: dict[str, float] = field(default_factory=dict)   # of the build, per stage


# -- the manifest ---------------------------------------------------------------------------------
def read_manifest(path: str | Path) -> list[Capture]:
    """Captures of a JSON (a list of {path, scene, source_format?, config?: {stage: {param:
    value}}}) or CSV (header `path,scene,source_format`, then optional `stage.param` columns)
    manifest. Relative paths are relative to the manifest's folder."""
    p = Path(path)
    if not p.is_file():
        raise InvalidArgument("manifest not found", path=str(p))
    text = p.read_text()
    rows = _json_rows(text, p) if p.suffix.lower() == ".json" else _csv_rows(text, p)
    captures = [_capture(r, i, p) for i, r in enumerate(rows, start=1)]
    if not captures:
        raise InvalidArgument("manifest lists no captures", path=str(p))
    seen: dict[str, int] = {}
    for c in captures:
        if c.scene in seen:
            raise InvalidArgument(f"scene {c.scene!r} is also on row {seen[c.scene]}",
                                  path=str(p), row=c.row, field="scene")
        seen[c.scene] = c.row
    return captures


def _json_rows(text: str, p: Path) -> list[dict]:
    try:
        rows = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidArgument(f"cannot parse JSON: {exc}", path=str(p)) from None
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise InvalidArgument("a JSON manifest is a list of objects", path=str(p))
    out = []
    for i, r in enumerate(rows, start=1):
        config = r.get("config") or {}
        if not isinstance(config, dict) or not all(isinstance(v, dict) for v in config.values()):
            raise InvalidArgument("config must be {stage: {param: value}}", path=str(p), row=i,
                                  field="config")
        unknown = set(r) - {*COLUMNS, "config"}
        if unknown:
            raise InvalidArgument(f"unknown keys {sorted(unknown)}", path=str(p), row=i)
        out.append({**{k: r.get(k) for k in COLUMNS},
                    "overrides": [f"{s}.{k}={json.dumps(v)}" for s, vals in config.items()
                                  for k, v in vals.items()]})
    return out


def _csv_rows(text: str, p: Path) -> list[dict]:
    reader = csv.DictReader(text.splitlines())
    header = reader.fieldnames or []
    missing = [c for c in ("path", "scene") if c not in header]
    if missing:
        raise InvalidArgument(f"CSV header lacks {missing} (columns: path,scene,source_format "
                              "and optional stage.param)", path=str(p), field=missing[0])
    extra = [c for c in header if c not in COLUMNS]
    bad = [c for c in extra if "." not in c]
    if bad:
        raise InvalidArgument(f"column {bad[0]!r} is neither path, scene, source_format nor "
                              "stage.param", path=str(p), field=bad[0])
    return [{**{k: r.get(k) for k in COLUMNS},
             "overrides": [f"{c}={r[c]}" for c in extra if (r.get(c) or "").strip()]}
            for r in reader]


def _capture(r: dict, row: int, manifest: Path) -> Capture:
    where = {"path": str(manifest), "row": row}
    path, scene = (r.get("path") or "").strip(), (r.get("scene") or "").strip()
    if not path:
        raise InvalidArgument("empty path", field="path", **where)
    if not scene:
        raise InvalidArgument("empty scene name", field="scene", **where)
    if not path.startswith("synthetic:"):
        path = str((manifest.parent / path).resolve())
    capture = Capture(path, scene, (r.get("source_format") or "").strip() or None,
                      list(r["overrides"]), row)
    try:
        capture.config()
    except InvalidArgument as exc:
        raise InvalidArgument(f"config override: {exc}", **where) from None
    return capture


# -- fingerprints ---------------------------------------------------------------------------------
def fingerprint(capture: Capture) -> str:
    """SHA-256 over the source (spec, or every file's relative path, size and mtime), its format
    and the full resolved configuration."""
    h = hashlib.sha256()
    config = capture.config().to_dict()
    h.update(json.dumps({"v": FINGERPRINT_VERSION, "format": capture.source_format,
                         "config": config}, sort_keys=True, default=str).encode())
    for item in _source_items(capture.path):
        h.update(item.encode())
    return h.hexdigest()


def _source_items(path: str) -> Iterator[str]:
    if path.startswith("synthetic:"):
        yield path
        return
    root = Path(path)
    if root.is_file():
        st = root.stat()
        yield f"{root.name}\0{st.st_size}\0{st.st_mtime_ns}\n"
        return
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames.sort()
        for name in sorted(filenames):
            f = Path(dirpath) / name
            st = f.stat()
            yield f"{f.relative_to(root)}\0{st.st_size}\0{st.st_mtime_ns}\n"


def committed_fingerprints(db) -> dict[str, tuple[str | None, int]]:
    """Scene -> (fingerprint recorded by its current version, or None; that version)."""
    from herodb.catalog import catalog

    out = {}
    for row in catalog(db).select(["name", "version", "stats"]).to_pylist():
        fleet = json.loads(row["stats"] or "{}").get("fleet") or {}
        out[row["name"]] = (fleet.get("fingerprint"), int(row["version"]))
    return out


# -- building (runs on a worker) ------------------------------------------------------------------
_EMBEDDERS: dict[str, Any] = {}     # one loaded embedder per worker process and spec


def build_payload(capture: Capture, digest: str, text_embedder=None) -> dict[str, Any]:
    """The scene graph of one capture as store-shaped Arrow tables plus embedding tables.
    `text_embedder` (a `RemoteTextEmbedder`) serves the text verifier when the capture's
    pipeline has no embedder of its own."""
    t0, c0, started = time.perf_counter(), time.process_time(), time.time()
    from herodb.validate import validate
    from ingest.api import make_embedder
    from ingest.graph_source import is_graph_source, scene_from_nav_graph
    from ingest.navigation import make_verifier
    from ingest.pipeline import run_pipeline
    from ingest.sources import open_source

    import_s = time.perf_counter() - t0
    waited = text_embedder.wait_s if text_embedder is not None else 0.0
    cfg = capture.config()
    source = open_source(capture.path, format=capture.source_format)
    stage_cpu: dict[str, float] = {}
    if is_graph_source(source):
        graph = scene_from_nav_graph(source)
    else:
        spec = cfg.embed.embedder
        if spec not in _EMBEDDERS:
            _EMBEDDERS[spec] = make_embedder(spec)
        embedder = _EMBEDDERS[spec]
        verifier = make_verifier(cfg.navigation, text_embedder) \
            if embedder is None and text_embedder is not None else None
        result = run_pipeline(source, cfg, embedder=embedder, verifier=verifier)
        graph, stage_cpu = result.graph, result.cpu
    graph.stats["fleet"] = {"fingerprint": digest, "source": capture.path,
                            "source_format": capture.source_format,
                            "overrides": capture.overrides}
    tables = validate(graph)
    return {"tables": tables, "source": graph.source, "params": graph.params,
            "stats": graph.stats, "host": os.uname().nodename, "pid": os.getpid(),
            "embeddings": [pa.table({"node_id": pa.array(e.node_ids, pa.int64()),
                                     "vector": pa.FixedSizeListArray.from_arrays(
                                         pa.array(e.vectors.reshape(-1), pa.float32()), e.dim)})
                           .replace_schema_metadata({"model_id": e.model_id})
                           for e in graph.embeddings],
            "build_s": time.perf_counter() - t0, "build_cpu_s": time.process_time() - c0,
            "started_at": started, "finished_at": time.time(), "import_s": import_s,
            "stage_cpu_s": stage_cpu,
            "text_wait_s": (text_embedder.wait_s - waited) if text_embedder is not None else 0.0}


def commit_payload(db, scene: str, payload: dict[str, Any]) -> int:
    import numpy as np

    from herodb.model import EmbeddingSet
    from herodb.scene import graph_from_tables

    graph = graph_from_tables(payload["tables"], source=payload["source"],
                              params=payload["params"], stats=payload["stats"])
    for t in payload["embeddings"]:
        dim = t.schema.field("vector").type.list_size
        vec = t.column("vector").combine_chunks().flatten().to_numpy().reshape(-1, dim)
        graph.embeddings.append(EmbeddingSet(t.schema.metadata[b"model_id"].decode(),
                                             t.column("node_id").to_numpy(),
                                             np.asarray(vec, np.float32)))
    return db.write_scene(scene, graph)


# -- running --------------------------------------------------------------------------------------
Report = Callable[[Outcome, int, int], None]     # (outcome, finished so far, total)


def run_manifest(db, captures: list[Capture], *, ray_address: str | None = None,
                 workers: int | None = None, retries: int = 2,
                 report: Report | None = None) -> list[Outcome]:
    """Build and commit every capture not already committed with the same fingerprint; returns
    one Outcome per capture in completion order. `ray_address` None builds in-process one after
    another; "local" starts a Ray instance with `workers` CPUs; anything else joins that cluster
    (at most `workers` captures in flight, default: the cluster's CPUs)."""
    report = report or (lambda outcome, done, total: None)
    outcomes: list[Outcome] = []
    todo: list[tuple[Capture, str]] = []
    committed = committed_fingerprints(db)
    for c in captures:
        digest = fingerprint(c)
        recorded, version = committed.get(c.scene, (None, None))
        if recorded == digest:
            outcomes.append(Outcome(c.scene, "skipped", version))
            report(outcomes[-1], len(outcomes), len(captures))
        else:
            todo.append((c, digest))
    runner = _run_local if ray_address is None else _run_ray
    for outcome in runner(db, todo, ray_address, workers, retries):
        outcomes.append(outcome)
        report(outcome, len(outcomes), len(captures))
    return outcomes


def _commit(db, capture: Capture, payload: dict, attempts: int) -> Outcome:
    t0 = time.perf_counter()
    try:
        version = commit_payload(db, capture.scene, payload)
    except HeroDBError as exc:
        return Outcome(capture.scene, "failed", attempts=attempts, build_s=payload["build_s"],
                       error=f"commit: {type(exc).__name__}: {exc}")
    return Outcome(capture.scene, "committed", version, attempts, payload["build_s"],
                   payload["build_cpu_s"], time.perf_counter() - t0,
                   worker=f"{payload['host']}:{payload['pid']}",
                   started_at=payload["started_at"], finished_at=payload["finished_at"],
                   import_s=payload["import_s"], text_wait_s=payload["text_wait_s"],
                   stage_cpu_s=payload["stage_cpu_s"])


def build_or_error(capture: Capture, digest: str, text_embedder=None) -> dict[str, Any]:
    """`build_payload`, or {"error": message, "retry": whether another try may help}: an input
    error (HeroDBError) will fail again, anything else (memory, a flaky disk) may not."""
    try:
        return build_payload(capture, digest, text_embedder)
    except HeroDBError as exc:
        return {"error": f"{type(exc).__name__}: {exc}", "retry": False}
    except Exception as exc:
        return {"error": "".join(traceback.format_exception_only(type(exc), exc)).strip(),
                "retry": True}


def _run_local(db, todo, ray_address, workers, retries) -> Iterator[Outcome]:
    if workers not in (None, 1):
        raise InvalidArgument("--workers needs --ray (without it captures are built one after "
                              "another in this process)", field="workers")
    for capture, digest in todo:
        for attempt in range(1, retries + 2):
            payload = build_or_error(capture, digest)
            if "error" not in payload:
                yield _commit(db, capture, payload, attempt)
                break
            if not payload["retry"] or attempt > retries:
                yield Outcome(capture.scene, "failed", attempts=attempt, error=payload["error"])
                break


def _run_ray(db, todo, ray_address, workers, retries) -> Iterator[Outcome]:
    try:
        import ray
    except ImportError:
        raise InvalidArgument("--ray needs the optional dependency ray: pip install "
                              "'herodb[ray]'", field="ray") from None
    # Ray prints its own notices (a worker died, ...) on stdout: keep stdout for our results
    with contextlib.redirect_stdout(sys.stderr):
        yield from _ray_loop(ray, db, todo, ray_address, workers, retries)


def _verifies_without_embedder(cfg: IngestConfig) -> bool:
    """Whether the text verifier would load its own model (the pipeline has no embedder)."""
    return cfg.embed.embedder == "none" and cfg.navigation.verifier in ("auto", "text")


# The local instance's autoscaler monitor is Ray's v2 one: v1's catches the SIGTERM of
# `ray.shutdown`, which stops the GCS first, and reports its own end to the stopped GCS until
# Ray kills it a second later, a second of every run (v2 simply exits). A local instance has
# nothing to autoscale either way. `ray.init` writes its session's spill directory into the dict
# it is given, so each run passes a copy (a second run would get the first one's).
LOCAL_RAY_CONFIG = {"enable_autoscaler_v2": True}


def _ray_loop(ray, db, todo, ray_address, workers, retries) -> Iterator[Outcome]:
    # one text model for the run, in this process, loading while Ray starts
    texts = DriverTexts(DEFAULT_TEXT_EMBEDDER) \
        if any(_verifies_without_embedder(c.config()) for c, _ in todo) else None
    started = not ray.is_initialized()
    try:
        if started:
            if ray_address == "local":
                ray.init(num_cpus=workers or 2, include_dashboard=False, log_to_driver=False,
                         _system_config=dict(LOCAL_RAY_CONFIG))
            else:
                ray.init(address=ray_address, log_to_driver=False)
        cap = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        # Ray itself runs a task again when its worker process dies (max_retries)
        remote = ray.remote(build_or_error).options(num_cpus=1, max_retries=retries)
        text = texts.handle() if texts else None
        queue, inflight = list(todo), {}
        attempts: dict[str, int] = {}

        def fill() -> None:
            while queue and len(inflight) < cap:
                capture, digest = queue.pop(0)
                attempts[capture.scene] = attempts.get(capture.scene, 0) + 1
                inflight[remote.remote(capture, digest, text)] = (capture, digest)

        while queue or inflight:
            fill()
            if texts and texts.pending is None:
                texts.start(ray)
            [ref], _ = ray.wait([*inflight, *([texts.pending] if texts else [])], num_returns=1)
            if texts and ref == texts.pending:
                texts.serve(ray)
                continue
            capture, digest = inflight.pop(ref)
            # the freed worker starts its next capture while this one is fetched and committed
            fill()
            n = attempts[capture.scene]
            try:
                payload = ray.get(ref)
            except ray.exceptions.RayError as exc:      # its workers died max_retries + 1 times
                yield Outcome(capture.scene, "failed", attempts=n,
                              error=f"{type(exc).__name__}: {str(exc).splitlines()[0]}")
                continue
            if "error" not in payload:
                yield _commit(db, capture, payload, n)
            elif payload["retry"] and n <= retries:
                queue.append((capture, digest))
            else:
                yield Outcome(capture.scene, "failed", attempts=n, error=payload["error"])
    finally:
        if texts:
            texts.close()
        if started:
            ray.shutdown()
