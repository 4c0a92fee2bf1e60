"""Fixtures for the dataset tests (synthetic episodes; no simulator is built)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

# pytest imports test modules by path (importlib mode); let them import their shared helper.
HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from polybot.data.store import DatasetStore


@pytest.fixture
def store(tmp_path: Path):
    with DatasetStore(tmp_path / "ds") as s:
        yield s
