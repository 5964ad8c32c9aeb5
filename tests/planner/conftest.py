"""Fixtures of the planner tests."""
from __future__ import annotations

import pytest


@pytest.fixture
def png_dir(tmp_path_factory):
    """PNG output lives under /tmp (pytest's tmp), never in the repo."""
    return tmp_path_factory.mktemp("planner_png")
