"""Crafted bundles are refused with ValidationError naming the file or field: paths outside
the bundle, symlinks, unchecked embeddings, another schema version, decompression bombs,
malformed manifests. And `herodb export` works in a fresh process and never deletes a
`.partial` it did not write."""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import herodb
from factories import small_house
from herodb.errors import InvalidArgument, ValidationError

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def db(tmp_path):
    with herodb.open(tmp_path / "db") as d:
        d.write_scene("house", small_house(30))
        yield d


@pytest.fixture
def bundle(db, tmp_path):
    return db.export_scene("house", tmp_path / "b")


def _manifest(bundle: Path) -> dict:
    return json.loads((bundle / "manifest.json").read_text())


def _save(bundle: Path, manifest: dict) -> None:
    (bundle / "manifest.json").write_text(json.dumps(manifest))


def _rehash(bundle: Path, manifest: dict, rel: str, rows: int) -> None:
    manifest["files"][rel] = {"rows": rows, "sha256": hashlib.sha256(
        (bundle / rel).read_bytes()).hexdigest()}
    _save(bundle, manifest)


def _refused(db, bundle, match: str) -> ValidationError:
    with pytest.raises(ValidationError, match=match) as info:
        db.import_scene(bundle, name="bad")
    assert [s.name for s in db.scenes()] == ["house"]
    return info.value


def test_paths_outside_the_bundle_are_not_followed(db, bundle, tmp_path):
    secret = tmp_path / "secret.parquet"
    pq.write_table(pa.table({"x": [1]}), secret)
    original = _manifest(bundle)
    for rel in ("../secret.parquet", str(secret), "tables/../../secret.parquet"):
        m = json.loads(json.dumps(original))
        m["files"][rel] = {"rows": 1, "sha256": hashlib.sha256(secret.read_bytes()).hexdigest()}
        _save(bundle, m)
        err = _refused(db, bundle, "relative and inside the bundle")
        assert "secret" not in (err.path or "")


def test_missing_and_existing_outside_files_are_told_apart_by_nothing(db, bundle, tmp_path):
    messages, original = [], _manifest(bundle)
    for target in ("/etc/passwd", "/no/such/file"):
        m = json.loads(json.dumps(original))
        m["files"][target] = {"rows": 1, "sha256": "0" * 64}
        _save(bundle, m)
        with pytest.raises(ValidationError) as info:
            db.import_scene(bundle, name="bad")
        messages.append(str(info.value).replace(repr(target), "T").replace(target, "T"))
    assert messages[0] == messages[1]


def test_symlinks_are_refused(db, bundle, tmp_path):
    rooms = bundle / "tables" / "rooms.parquet"
    real = tmp_path / "rooms.parquet"
    rooms.rename(real)
    os.symlink(real, rooms)
    _refused(db, bundle, "symbolic links")


def test_embeddings_file_must_be_checked(db, bundle):
    m = _manifest(bundle)
    extra = bundle / "vectors" / "extra.parquet"
    pq.write_table(pa.table({"node_id": pa.array([1], pa.int64()), "vector": pa.array(
        [[0.0] * 4], pa.list_(pa.float32(), 4))}), extra)
    m["embeddings"][0]["file"] = "vectors/extra.parquet"   # not in files: never checksummed
    _save(bundle, m)
    _refused(db, bundle, "not among the checked files")


def test_embeddings_of_the_wrong_shape_are_refused(db, bundle):
    m = _manifest(bundle)
    rel = m["embeddings"][0]["file"]
    pq.write_table(pa.table({"node_id": ["a", "b"], "vector": [1.0, 2.0]}), bundle / rel)
    _rehash(bundle, m, rel, 2)
    _refused(db, bundle, "expected columns node_id")


def test_schema_version_is_checked(db, bundle):
    m = _manifest(bundle)
    m["schema_version"] = 99
    _save(bundle, m)
    _refused(db, bundle, "schema version 99")


def test_decompression_bomb_is_refused(db, bundle):
    m = _manifest(bundle)
    rel = "tables/buildings.parquet"
    rows = 20_000
    bomb = pa.table({"building_id": pa.array(np.zeros(rows, np.int64)),
                     "name": pa.array(["x" * 20_000] * rows)})   # ~400 MB decoded
    pq.write_table(bomb, bundle / rel, compression="zstd", row_group_size=rows)
    assert (bundle / rel).stat().st_size < 2_000_000
    _rehash(bundle, m, rel, rows)
    _refused(db, bundle, "decodes to")


@pytest.mark.parametrize("edit, match", [
    (lambda m: m.update(files=[]), "files"),
    (lambda m: m.update(embeddings=[{"model_id": 3}]), "embeddings"),
    (lambda m: m["files"]["tables/rooms.parquet"].update(rows="many"), "rows"),
    (lambda m: m.update(scene=None), "scene"),
    (lambda m: m.update(params=[1]), "params"),
])
def test_malformed_manifests_are_validation_errors(db, bundle, edit, match):
    m = _manifest(bundle)
    edit(m)
    _save(bundle, m)
    err = _refused(db, bundle, None)
    assert match in (err.field or "") + str(err)


def test_tables_with_foreign_columns_are_validation_errors(db, bundle):
    m = _manifest(bundle)
    rel = "tables/rooms.parquet"
    pq.write_table(pa.table({"nonsense": [1, 2]}), bundle / rel)
    _rehash(bundle, m, rel, 2)
    _refused(db, bundle, "columns")


def test_deeply_nested_manifest_is_a_validation_error(db, bundle):
    (bundle / "manifest.json").write_text("[" * 100_000 + "]" * 100_000)
    _refused(db, bundle, "manifest")


def _cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{REPO / 'clients' / 'python'}"}
    return subprocess.run([sys.executable, "-m", "herodb.cli", *args], capture_output=True,
                          text=True, env=env, timeout=300)


def test_export_in_a_fresh_process(tmp_path):
    with herodb.open(tmp_path / "db") as d:
        d.write_scene("house", small_house(10))
    out = tmp_path / "bundle"
    r = _cli("export", "house", str(out), "--db", str(tmp_path / "db"))
    assert r.returncode == 0, r.stderr
    assert (out / "manifest.json").is_file() and not (tmp_path / "bundle.partial").exists()
    with herodb.open(tmp_path / "db2") as d2:
        assert d2.import_scene(out) == ("house", 1)


def test_export_leaves_a_foreign_partial_alone(db, tmp_path):
    partial = tmp_path / "out.partial"
    partial.mkdir()
    (partial / "keep.txt").write_text("mine")
    with pytest.raises(InvalidArgument, match="partial"):
        db.export_scene("house", tmp_path / "out")
    assert (partial / "keep.txt").read_text() == "mine"
    assert not (tmp_path / "out").exists()
