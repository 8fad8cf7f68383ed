"""``deferred``: a stand-in that imports its module on the first call only."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from workbench.core import deferred


def test_deferred_imports_its_module_when_first_called(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    probe = "class Box:\n    def __init__(self, n):\n        self.n = n\n"
    (tmp_path / "wb_deferred_probe.py").write_text(probe)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "wb_deferred_probe", raising=False)
    box = deferred("wb_deferred_probe", "Box")
    assert "wb_deferred_probe" not in sys.modules
    assert box(3).n == 3
    assert "wb_deferred_probe" in sys.modules
    assert box.__name__ == "Box"


def test_a_missing_module_fails_on_the_call_not_before() -> None:
    missing = deferred("wb_no_such_module", "f")
    with pytest.raises(ModuleNotFoundError):
        missing()
