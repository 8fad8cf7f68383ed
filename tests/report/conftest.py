"""Fixtures of the report tests: the known store of ``knownstore.py`` (on the import path)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from knownstore import make_known_store


@pytest.fixture
def known_store(tmp_path: Path) -> Path:
    """The store of :data:`knownstore.KNOWN`, labelled."""
    return make_known_store(tmp_path / "known")
