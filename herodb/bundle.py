"""Export / import of one scene version as a self-describing bundle directory:

    manifest.json        format name and version, scene, schema version, source, params, stats,
                         and for every file its row count and SHA-256
    tables/<name>.parquet  the store tables of the version (without scene/version keys;
                         `contains` edges are derived again on import)
    vectors/<i>.parquet  node_id + vector per embedding space

Import verifies every checksum and row count before reading anything, then goes through
`write_scene`, so a bundle gets exactly the validation a client write gets."""
from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from herodb.errors import InvalidArgument, ValidationError
from herodb.model import EmbeddingSet
from herodb.schema import SCHEMA_VERSION, TABLES

if TYPE_CHECKING:
    from herodb.scene import Scene
    from herodb.store import Database

FORMAT = "herodb-bundle"
FORMAT_VERSION = 1


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def export_bundle(scene: "Scene", out: Path) -> Path:
    if out.exists():
        raise InvalidArgument("bundle path already exists; choose a new one", path=str(out))
    tmp = out.with_name(out.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    (tmp / "tables").mkdir(parents=True)
    (tmp / "vectors").mkdir()
    files = {}
    for name in TABLES:
        t = scene.table(name)
        if name == "edges":
            t = t.filter(pc.not_equal(t.column("kind"), "contains"))
        rel = f"tables/{name}.parquet"
        pq.write_table(t, tmp / rel)
        files[rel] = {"rows": t.num_rows}
    spaces = []
    for i, s in enumerate(scene.embeddings):
        es = scene.embedding_set(s["model_id"])
        t = pa.table({"node_id": pa.array(es.node_ids, pa.int64()),
                      "vector": pa.FixedSizeListArray.from_arrays(
                          pa.array(es.vectors.reshape(-1), pa.float32()), es.dim)})
        rel = f"vectors/{i}.parquet"
        pq.write_table(t, tmp / rel)
        files[rel] = {"rows": t.num_rows}
        spaces.append({"model_id": s["model_id"], "dim": es.dim, "file": rel})
    for rel, info in files.items():
        info["sha256"] = _sha256(tmp / rel)
    manifest = {"format": FORMAT, "format_version": FORMAT_VERSION,
                "schema_version": SCHEMA_VERSION, "scene": scene.name, "version": scene.version,
                "source": scene.source, "params": scene.params, "stats": scene.stats,
                "embeddings": spaces, "files": files}
    (tmp / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True))
    tmp.rename(out)
    return out


def read_manifest(path: Path) -> dict:
    mpath = path / "manifest.json"
    if not mpath.is_file():
        raise ValidationError("not a HeroDB bundle (no manifest.json)", path=str(path))
    try:
        manifest = json.loads(mpath.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValidationError(f"unreadable manifest: {exc}", path=str(mpath)) from None
    if manifest.get("format") != FORMAT:
        raise ValidationError(f"format is {manifest.get('format')!r}, not {FORMAT!r}",
                              path=str(mpath), field="format")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise ValidationError(f"bundle format version {manifest.get('format_version')} is not "
                              f"supported (this HeroDB reads {FORMAT_VERSION})",
                              path=str(mpath), field="format_version")
    expected = {f"tables/{t}.parquet" for t in TABLES}
    missing = expected - set(manifest.get("files", {}))
    if missing:
        raise ValidationError(f"manifest lists no {sorted(missing)}", path=str(mpath),
                              field="files")
    for rel, info in manifest["files"].items():
        f = path / rel
        if not f.is_file():
            raise ValidationError("file listed in the manifest is missing", path=str(f))
        if _sha256(f) != info.get("sha256"):
            raise ValidationError("checksum mismatch: the bundle was modified or truncated",
                                  path=str(f), field="sha256")
    return manifest


def import_bundle(db: "Database", path: Path, name: str | None) -> tuple[str, int]:
    from herodb.scene import graph_from_tables

    manifest = read_manifest(path)
    tables = {}
    for t in TABLES:
        rel = f"tables/{t}.parquet"
        table = pq.read_table(path / rel)
        if table.num_rows != manifest["files"][rel]["rows"]:
            raise ValidationError("row count differs from the manifest", path=str(path / rel))
        tables[t] = table
    graph = graph_from_tables(tables, source=manifest.get("source"),
                              params=manifest.get("params", {}), stats=manifest.get("stats", {}))
    for space in manifest.get("embeddings", []):
        v = pq.read_table(path / space["file"])
        vec = np.asarray(v.column("vector").to_pylist(), np.float32).reshape(len(v), -1)
        graph.embeddings.append(EmbeddingSet(space["model_id"],
                                             np.asarray(v.column("node_id").to_pylist()), vec))
    scene_name = name or manifest["scene"]
    return scene_name, db.write_scene(scene_name, graph)
