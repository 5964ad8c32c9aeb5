"""Fixtures of the source-reader tests: small copies of real 7-Scenes frames in tmp dirs, which
tests may break (the shared data is never written)."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def seven(shared_data) -> Path:
    return shared_data / "7scenes-redkitchen"


@pytest.fixture
def seven_copy(seven, tmp_path):
    """`seven_copy(n)`: a 7-Scenes folder in tmp with the first `n` frames (copied, not linked)."""
    def make(n: int = 10) -> Path:
        root = tmp_path / "7scenes"
        (root / "frames").mkdir(parents=True)
        for name in ("camera-intrinsics.txt", "gravity-direction.txt"):
            shutil.copy(seven / name, root / name)
        for pose in sorted((seven / "frames").glob("*.pose.txt"))[:n]:
            stem = pose.name[: -len(".pose.txt")]
            for suffix in (".color.jpg", ".depth.png", ".pose.txt"):
                name = f"{stem}{suffix}"
                shutil.copy(seven / "frames" / name, root / "frames" / name)
        return root
    return make
