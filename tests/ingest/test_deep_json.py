"""Deeply nested JSON in a source is a clear InvalidArgument naming the file, never a raw
RecursionError."""
from __future__ import annotations

import pytest

from herodb.errors import InvalidArgument
from ingest.sources import open_source
from ingest.sources.mp3d import read_connectivity


def test_deeply_nested_connectivity_json(tmp_path):
    f = tmp_path / "X_connectivity.json"
    f.write_text("[" * 200_000 + "]" * 200_000)
    with pytest.raises(InvalidArgument) as info:
        read_connectivity(f)
    assert info.value.path == str(f)


def test_deeply_nested_manifest(tmp_path):
    (tmp_path / "manifest.json").write_text('{"frames": ' + "[" * 200_000 + "]" * 200_000 + "}")
    with pytest.raises(InvalidArgument):
        open_source(tmp_path, format="manifest")
