"""Tests of the Python package: run from anywhere, they work in the repository's root (the
scenario paths are relative to it) with a private XDG_RUNTIME_DIR for Mesa."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Iterator

import pytest

ROOT = Path(__file__).resolve().parents[2]
"""The repository's root."""
POOL = "scenarios/pool_formation.toml"
"""The main job."""
TRUTH = {"sensing.mode": "truth"}

if "XDG_RUNTIME_DIR" not in os.environ:
    os.environ["XDG_RUNTIME_DIR"] = tempfile.mkdtemp(prefix="xdg-shoal-")


@pytest.fixture(autouse=True)
def in_repository_root(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    monkeypatch.chdir(ROOT)
    yield
