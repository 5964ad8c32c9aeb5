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
    """Write the bundle beside `out` as `OUT.partial`, then rename it; a failed export removes
    what it wrote, and a `.partial` it did not write is never touched."""
    if out.exists():
        raise InvalidArgument("bundle path already exists; choose a new one", path=str(out))
    tmp = out.with_name(out.name + ".partial")
    try:
        tmp.mkdir(parents=True)
    except FileExistsError:
        raise InvalidArgument("a partial bundle (an unfinished export, or something else) is "
                              "in the way; remove it or choose a new name",
                              path=str(tmp)) from None
    try:
        _write_bundle(scene, tmp)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def _write_bundle(scene: "Scene", tmp: Path) -> None:
    (tmp / "tables").mkdir()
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


# Decoded bytes a bundle may expand to: a floor map compresses well, a crafted file far better.
MAX_EXPANSION = 200          # decoded bytes per stored byte, beyond the allowance
EXPANSION_ALLOWANCE = 64 << 20


# Bundles of schema 3 differ only in floor maps without the `static` layer (read as unknown).
READABLE_SCHEMAS = (3, SCHEMA_VERSION)


def read_manifest(path: Path) -> dict:
    """The manifest, with its shape, every file's place and checksum verified."""
    mpath = path / "manifest.json"
    if mpath.is_symlink() or not mpath.is_file():
        raise ValidationError("not a HeroDB bundle (no manifest.json)", path=str(path))
    try:
        manifest = json.loads(mpath.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ValidationError(f"unreadable manifest: {exc}", path=str(mpath)) from None
    if not isinstance(manifest, dict):
        raise ValidationError("the manifest is not a JSON object", path=str(mpath))
    _check_field(manifest, "format", str, mpath)
    if manifest["format"] != FORMAT:
        raise ValidationError(f"format is {manifest['format']!r}, not {FORMAT!r}",
                              path=str(mpath), field="format")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise ValidationError(f"bundle format version {manifest.get('format_version')!r} is "
                              f"not supported (this HeroDB reads {FORMAT_VERSION})",
                              path=str(mpath), field="format_version")
    if manifest.get("schema_version") not in READABLE_SCHEMAS:
        raise ValidationError(f"bundle schema version {manifest.get('schema_version')!r} is "
                              f"not supported (this HeroDB has schema {SCHEMA_VERSION})",
                              path=str(mpath), field="schema_version")
    _check_field(manifest, "scene", str, mpath)
    for key in ("params", "stats"):
        _check_field(manifest, key, dict, mpath, required=False)
    _check_field(manifest, "source", str, mpath, required=False, nullable=True)
    files = _check_field(manifest, "files", dict, mpath)
    spaces = _check_field(manifest, "embeddings", list, mpath, required=False)
    expected = {f"tables/{t}.parquet" for t in TABLES}
    missing = expected - set(files)
    if missing:
        raise ValidationError(f"manifest lists no {sorted(missing)}", path=str(mpath),
                              field="files")
    for i, space in enumerate(spaces):
        where = f"embeddings[{i}]"
        if not isinstance(space, dict) or not isinstance(space.get("model_id"), str) or \
                not isinstance(space.get("file"), str) or \
                not _whole(space.get("dim"), minimum=1):
            raise ValidationError("expected {model_id: str, dim: int >= 1, file: str}",
                                  path=str(mpath), field=where)
        if space["file"] not in files:
            raise ValidationError("the embeddings file is not among the checked files",
                                  path=str(mpath), field=f"{where}.file")
    for rel, info in files.items():
        if not isinstance(info, dict) or not isinstance(info.get("sha256"), str) or \
                not _whole(info.get("rows"), minimum=0):
            raise ValidationError("expected {rows: int, sha256: str}", path=str(mpath),
                                  field=f"files[{rel!r}]")
        f = _inside(path, rel, mpath)
        if _sha256(f) != info["sha256"]:
            raise ValidationError("checksum mismatch: the bundle was modified or truncated",
                                  path=str(f), field="sha256")
    return manifest


def _check_field(manifest: dict, key: str, kind: type, mpath: Path, *, required: bool = True,
                 nullable: bool = False):
    if key not in manifest:
        if required:
            raise ValidationError(f"the manifest has no {key!r}", path=str(mpath), field=key)
        return kind()
    value = manifest[key]
    if (value is None and nullable) or isinstance(value, kind):
        return value
    raise ValidationError(f"expected {kind.__name__}, got {type(value).__name__}",
                          path=str(mpath), field=key)


def _whole(value, minimum: int) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= minimum


def _inside(root: Path, rel: str, mpath: Path) -> Path:
    """`root/rel` if `rel` is a plain relative path to a regular file inside the bundle with no
    symlink on the way; what lies outside the bundle is never looked at."""
    parts = Path(rel).parts
    if not rel or Path(rel).is_absolute() or any(p in ("..", ".", "") for p in parts) or \
            "\\" in rel or "\0" in rel:
        raise ValidationError("file paths must be relative and inside the bundle",
                              path=str(mpath), field=f"files[{rel!r}]")
    f = root
    for part in parts:
        f = f / part
        if f.is_symlink():
            raise ValidationError("bundles may not contain symbolic links", path=str(f))
    if not f.is_file():
        raise ValidationError("file listed in the manifest is missing", path=str(f))
    return f


def _read_parquet(f: Path, rows: int, budget: list[int]) -> pa.Table:
    """A Parquet file of the bundle, refused before decoding if it claims more rows or bytes
    than allowed, and while decoding if it expands beyond what is left of `budget`."""
    try:
        pf = pq.ParquetFile(f)
        meta = pf.metadata
        if meta.num_rows != rows:
            raise ValidationError("row count differs from the manifest", path=str(f))
        declared = sum(meta.row_group(i).total_byte_size for i in range(meta.num_row_groups))
        if declared > budget[0]:
            raise ValidationError(f"the file decodes to {declared} bytes, more than this "
                                  "bundle's size allows", path=str(f))
        groups = []
        for i in range(meta.num_row_groups):
            g = pf.read_row_group(i)
            budget[0] -= g.nbytes
            if budget[0] < 0:
                raise ValidationError("the file decodes to more bytes than this bundle's "
                                      "size allows", path=str(f))
            groups.append(g)
        return pa.concat_tables(groups) if groups else pf.schema_arrow.empty_table()
    except (pa.ArrowException, OSError) as exc:
        raise ValidationError(f"unreadable Parquet file: {exc}", path=str(f)) from None


def _vectors(f: Path, space: dict, rows: int, budget: list[int]) -> EmbeddingSet:
    v = _read_parquet(f, rows, budget)
    dim = space["dim"]
    if set(v.column_names) != {"node_id", "vector"} or \
            not pa.types.is_integer(v.schema.field("node_id").type) or \
            v.schema.field("vector").type != pa.list_(pa.float32(), dim):
        raise ValidationError(f"expected columns node_id (integer) and vector (float32 x "
                              f"{dim}); found {v.schema}", path=str(f))
    vec = v.column("vector").combine_chunks()
    if vec.null_count or v.column("node_id").null_count:
        raise ValidationError("null node ids or vectors", path=str(f))
    values = np.asarray(vec.flatten().to_numpy(zero_copy_only=False), np.float32)
    return EmbeddingSet(space["model_id"], v.column("node_id").to_numpy().astype(np.int64),
                        values.reshape(len(v), dim))


def import_bundle(db: "Database", path: Path, name: str | None) -> tuple[str, int]:
    from herodb.scene import graph_from_tables

    manifest = read_manifest(path)
    files = manifest["files"]
    stored = sum((path / rel).stat().st_size for rel in files)
    budget = [EXPANSION_ALLOWANCE + MAX_EXPANSION * stored]
    tables = {}
    for t in TABLES:
        rel = f"tables/{t}.parquet"
        tables[t] = _read_parquet(path / rel, files[rel]["rows"], budget)
    try:
        graph = graph_from_tables(tables, source=manifest.get("source"),
                                  params=manifest.get("params", {}),
                                  stats=manifest.get("stats", {}))
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ValidationError(f"the tables do not have the store's columns: "
                              f"{type(exc).__name__}: {exc}", path=str(path)) from None
    for space in manifest.get("embeddings", []):
        graph.embeddings.append(_vectors(path / space["file"], space,
                                         files[space["file"]]["rows"], budget))
    scene_name = name or manifest["scene"]
    return scene_name, db.write_scene(scene_name, graph)
