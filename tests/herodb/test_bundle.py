"""Export / import: lossless round trip; tampered or truncated bundles refused."""
from __future__ import annotations

import json

import pytest

import herodb
from factories import small_house
from herodb.errors import InvalidArgument, ValidationError
from herodb.schema import TABLES


@pytest.fixture
def db(tmp_path):
    with herodb.open(tmp_path / "db") as d:
        d.write_scene("house", small_house(30))
        yield d


def _contents(scene):
    out = {t: scene.table(t).to_pylist() for t in TABLES}
    emb = scene.embedding_set(scene.embeddings[0]["model_id"])
    out["vectors"] = sorted(zip(emb.node_ids.tolist(), emb.vectors.tolist()))
    out["meta"] = (scene.source, scene.params, scene.stats, scene.embeddings)
    return out


def test_round_trip_is_lossless(db, tmp_path):
    bundle = db.export_scene("house", tmp_path / "b1")
    manifest = json.loads((bundle / "manifest.json").read_text())
    assert manifest["format"] == "herodb-bundle" and manifest["scene"] == "house"
    assert all(len(f["sha256"]) == 64 for f in manifest["files"].values())
    with herodb.open(tmp_path / "other") as other:
        assert other.import_scene(bundle) == ("house", 1)
        assert _contents(other.scene("house")) == _contents(db.scene("house"))
        other.export_scene("house", tmp_path / "b2")
    for rel in manifest["files"]:
        assert (tmp_path / "b1" / rel).read_bytes() == (tmp_path / "b2" / rel).read_bytes()


def test_import_as_new_version_under_another_name(db, tmp_path):
    bundle = db.export_scene("house", tmp_path / "b")
    assert db.import_scene(bundle, name="copy") == ("copy", 1)
    assert db.import_scene(bundle) == ("house", 2)


def test_tampered_bundle_is_refused(db, tmp_path):
    bundle = db.export_scene("house", tmp_path / "b")
    f = bundle / "tables" / "objects.parquet"
    data = bytearray(f.read_bytes())
    data[len(data) // 2] ^= 0xFF
    f.write_bytes(bytes(data))
    with pytest.raises(ValidationError, match="checksum mismatch") as info:
        db.import_scene(bundle, name="bad")
    assert "objects.parquet" in str(info.value)
    assert [s.name for s in db.scenes()] == ["house"]


def test_truncated_bundle_is_refused(db, tmp_path):
    bundle = db.export_scene("house", tmp_path / "b")
    f = bundle / "vectors" / "0.parquet"
    f.write_bytes(f.read_bytes()[:100])
    with pytest.raises(ValidationError, match="checksum mismatch"):
        db.import_scene(bundle, name="bad")
    (bundle / "tables" / "rooms.parquet").unlink()
    with pytest.raises(ValidationError, match="missing"):
        db.import_scene(bundle, name="bad")
    assert [s.name for s in db.scenes()] == ["house"]


def test_not_a_bundle_and_existing_target(db, tmp_path):
    with pytest.raises(ValidationError, match="no manifest.json"):
        db.import_scene(tmp_path)
    (tmp_path / "taken").mkdir()
    with pytest.raises(InvalidArgument, match="already exists"):
        db.export_scene("house", tmp_path / "taken")
