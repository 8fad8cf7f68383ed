"""Shared test fixtures: where the real bags are, and the factory module on the path."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from hypothesis import settings

# The suite is deterministic: property tests draw the same examples on every run (a red CI run can be
# reproduced, a green one cannot turn red by luck). HYPOTHESIS_PROFILE=explore draws fresh ones.
settings.register_profile("repro", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repro"))

REPO = Path(__file__).resolve().parents[1]
REALBAGS = REPO.parent / "shared" / "realbags"

sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture
def realbags() -> Path:
    """The folder of real bags beside the checkout; skips when a fresh clone does not have it."""
    if not REALBAGS.is_dir():
        pytest.skip(f"{REALBAGS} not present: the real-bag tests need ../shared/realbags")
    return REALBAGS
