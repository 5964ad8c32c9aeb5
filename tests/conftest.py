"""Session fixtures shared by every test package."""
from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The real data sets of `../shared/data` (relative to the repository root), read in place.
    Missing data is an error, not a skip: the tests that need it must not pass silently."""
    path = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data").resolve()
    if not (path / "README.md").is_file():
        pytest.fail(f"shared test data not found at {path}; it must sit beside the repository "
                    f"as ../shared/data", pytrace=False)
    return path
