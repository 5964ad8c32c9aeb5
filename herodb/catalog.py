"""Many scenes in one database: the current version of every scene in one query, scenes chosen by
their metadata, and search over all of them at once.

    catalog(db)                                   # scene_id, name, version, source, params, stats
    find_scenes(db, source="mp3d", min_objects=1) # names whose current version matches
    search_scenes(db, "piano", k=10)              # top-k nodes over every scene, scene per hit

Aggregates across scenes are plain SQL over the current-version views (`db.sql`, docs/scale.md):
`SELECT s.name, count(*) FROM objects o JOIN scenes s USING (scene_id) WHERE o.label = 'piano'
GROUP BY s.name`.
"""
from __future__ import annotations

import json
from functools import lru_cache
from typing import Any, Sequence

import numpy as np
import pyarrow as pa

from herodb.errors import FailedPrecondition, InvalidArgument

# At most this many named scenes are searched one by one, exactly (their matrices cached in
# memory); more go to the vector index (db.derived keeps 64 vector matrices: half of them).
FEW_SCENES = 32


def catalog(db) -> pa.Table:
    """One row per scene at its current version, from a single query."""
    return db.cursor().sql(
        "SELECT s.scene_id, s.name, s.current_version AS version, v.source, v.params, v.stats "
        "FROM store.scenes s JOIN store.scene_versions v ON v.scene_id = s.scene_id "
        "AND v.version = s.current_version ORDER BY s.name").to_arrow_table()


def find_scenes(db, *, source: str | None = None, min_objects: int | None = None,
                stats: dict[str, Any] | None = None) -> list[str]:
    """Names of the scenes whose current version's source contains `source`, that has at least
    `min_objects` objects, and whose stats hold every `stats` key with that value (dotted keys
    reach into nested stats: {"fleet.source_format": "7scenes"})."""
    out = []
    for row in catalog(db).to_pylist():
        st = json.loads(row["stats"] or "{}")
        if source is not None and source not in (row["source"] or ""):
            continue
        if min_objects is not None and st.get("counts", {}).get("objects", 0) < min_objects:
            continue
        if stats and any(_dig(st, key) != value for key, value in stats.items()):
            continue
        out.append(row["name"])
    return out


def _dig(data: dict, dotted: str) -> Any:
    for part in dotted.split("."):
        if not isinstance(data, dict) or part not in data:
            return None
        data = data[part]
    return data


def search_scenes(db, text: str | None = None, vector: Sequence[float] | None = None, *,
                  k: int = 10, layer: str | None = None, space: str | None = None,
                  scenes: Sequence[str] | None = None) -> pa.Table:
    """Top-k nodes over the current versions of every scene (or of `scenes`) by cosine
    similarity to a text (embedded in the space) or a vector; `scene` names each hit's scene."""
    if not 1 <= int(k) <= 10_000:
        raise InvalidArgument("k must be between 1 and 10000", field="k")
    spaces = db.vectors.dims()
    if not spaces:
        raise FailedPrecondition("no scene in this database has embeddings")
    if space is None:
        if len(spaces) > 1:
            raise InvalidArgument(f"several embedding spaces ({', '.join(sorted(spaces))}): "
                                  "name one", field="space")
        space = next(iter(spaces))
    if space not in spaces:
        raise FailedPrecondition(f"no vectors in space {space!r}; spaces: "
                                 f"{', '.join(sorted(spaces))}")
    rows = catalog(db).select(["scene_id", "name", "version"]).to_pylist()
    if scenes is not None:
        known = {r["name"] for r in rows}
        missing = [s for s in scenes if s not in known]
        if missing:
            raise InvalidArgument(f"no scene named {missing[0]!r}", field="scenes")
        rows = [r for r in rows if r["name"] in set(scenes)]
    if vector is None:
        if not text:
            raise InvalidArgument("give a text or a vector", field="text")
        vector = _text_vector(space, text)
    vector = np.asarray(vector, dtype=np.float32).reshape(-1)
    if vector.size != spaces[space]:
        raise InvalidArgument(f"query vector has {vector.size} dimensions; space {space!r} has "
                              f"{spaces[space]}", field="vector")
    if scenes is not None and len(rows) <= FEW_SCENES:
        hits = _search_each(db, space, vector, rows, int(k), layer)
    else:
        hits = db.vectors.search_versions(space, vector,
                                          {r["scene_id"]: r["version"] for r in rows},
                                          k=int(k), layer=layer, all_scenes=scenes is None)
    names = {r["scene_id"]: r["name"] for r in rows}
    return hits.append_column("scene", pa.array([names[s] for s in hits["scene_id"].to_pylist()],
                                                pa.string()))


def _search_each(db, space: str, vector: np.ndarray, rows: list[dict], k: int,
                 layer: str | None) -> pa.Table:
    """Exact top-k over a few named scenes: each version's matrix in memory (cached per
    committed version, as `Scene.search` does), merged; an IVF index probed under a filter
    that keeps a few scenes misses neighbours outside the probed partitions."""
    parts = []
    for r in rows:
        sid, version = r["scene_id"], r["version"]
        matrix = db.derived.get(sid, version, ("matrix", space),
                                lambda sid=sid, version=version: db.vectors.version_matrix(
                                    space, scene_id=sid, version=version))
        hits = (matrix.search(vector, k=k, layer=layer) if matrix is not None else
                db.vectors.search(space, vector, scene_id=sid, version=version, k=k,
                                  layer=layer))
        parts.append(hits.append_column("scene_id", pa.array([sid] * hits.num_rows, pa.int64())))
    order = [("score", "descending"), ("scene_id", "ascending"), ("node_id", "ascending")]
    return pa.concat_tables(parts).sort_by(order).slice(0, k)


@lru_cache(maxsize=4)
def _embedder(model_id: str):
    from herodb.embed import load_embedder

    return load_embedder(model_id)


@lru_cache(maxsize=1024)
def _text_vector(model_id: str, text: str) -> np.ndarray:
    """Query texts repeat (the same few object names): embed each once."""
    vec = np.asarray(_embedder(model_id).embed_text([text])[0], dtype=np.float32)
    vec.setflags(write=False)
    return vec
