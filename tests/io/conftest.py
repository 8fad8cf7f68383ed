"""Fixtures of the io tests: where ../shared/realbags is (skipping when it is absent), and the
bag factories of ``bagfiles.py`` on the import path."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bagfiles import REALBAGS


@pytest.fixture
def realbags() -> Path:
    if not REALBAGS.is_dir():
        pytest.skip(f"../shared/realbags not present: {REALBAGS} is missing")
    return REALBAGS.resolve()

