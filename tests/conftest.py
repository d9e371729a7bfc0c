"""Shared fixtures: a tiny valid scene folder."""

from __future__ import annotations

from pathlib import Path

import pytest
from scenes import write_scene


@pytest.fixture
def scene_dir(tmp_path: Path) -> Path:
    """A fresh copy of the tiny scene."""
    return write_scene(tmp_path / "scene")
