"""Fixtures of the features tests: the synthetic scene factory of ``scenes.py`` on the import path."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
