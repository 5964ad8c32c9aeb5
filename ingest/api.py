"""`ingest(db, source, scene)`: build a scene graph from a source and commit it as one version
(bound as `Database.ingest`)."""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from herodb.errors import FailedPrecondition, InvalidArgument
from ingest.config import IngestConfig, from_dict, load_config
from ingest.pipeline import IngestResult, Progress, run_pipeline

log = logging.getLogger(__name__)


def ingest(db, source, scene: str, format: str | None = None,
           config: IngestConfig | dict | str | Path | None = None,
           progress: Progress | None = None) -> int:
    """Ingest `source` (a path, or an opened source) into `db` as the next version of `scene`;
    returns the version. `config` is an IngestConfig, a {stage: {param: value}} dict or a TOML/JSON
    file. Nothing is written unless every stage succeeds."""
    from ingest.graph_source import is_graph_source, scene_from_nav_graph
    from ingest.sources import open_source

    if isinstance(source, (str, Path)):
        source = open_source(source, format=format)
    if is_graph_source(source):       # a navigation graph given as such: stored, not perceived
        return db.write_scene(scene, scene_from_nav_graph(source))
    result = build(source, config=config, progress=progress)
    return db.write_scene(scene, result.graph)


def build(source, format: str | None = None, config: IngestConfig | dict | str | Path | None = None,
          progress: Progress | None = None, **components: Any) -> IngestResult:
    """Run the pipeline without committing (benchmarks, the demo's rendering). `components` may
    name `embedder`, `mask_provider` or `verifier` instances that override the config's."""
    from ingest.sources import open_source

    cfg = as_config(config)
    src = open_source(source, format=format) if isinstance(source, (str, Path)) else source
    components.setdefault("embedder", make_embedder(cfg.embed.embedder))
    return run_pipeline(src, cfg, progress=progress, **components)


def as_config(config: IngestConfig | dict | str | Path | None) -> IngestConfig:
    if config is None:
        return IngestConfig()
    if isinstance(config, IngestConfig):
        return config
    if isinstance(config, dict):
        return from_dict(config)
    if isinstance(config, (str, Path)):
        return load_config(config)
    raise InvalidArgument(f"config must be an IngestConfig, a dict or a file path, got "
                          f"{type(config).__name__}", field="config")


def make_embedder(spec: str):
    """'none' -> None; 'auto' -> the shipped text embedder when it loads (no image weights exist
    offline), else None; anything else -> `herodb.embed.load_embedder(spec)`."""
    from herodb.embed import load_embedder
    from herodb.embed.registry import DEFAULT_TEXT_EMBEDDER

    if spec == "none":
        return None
    if spec == "auto":
        try:
            return load_embedder(DEFAULT_TEXT_EMBEDDER)
        except (FailedPrecondition, ImportError, OSError) as exc:
            log.warning("no embedder available (%s); nodes get no vectors", exc)
            return None
    return load_embedder(spec)
