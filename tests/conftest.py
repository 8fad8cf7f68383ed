"""Shared test fixtures: where the real bags are, and the factory module on the path."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
REALBAGS = REPO.parent / "shared" / "realbags"

sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture
def realbags() -> Path:
    """The folder of real bags beside the checkout; skips when a fresh clone does not have it."""
    if not REALBAGS.is_dir():
        pytest.skip(f"{REALBAGS} not present: the real-bag tests need ../shared/realbags")
    return REALBAGS
