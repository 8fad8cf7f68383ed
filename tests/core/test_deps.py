"""``deferred``: a stand-in that imports its module on the first call only; ``DeferredMapping``: values
imported on their first lookup."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from workbench.core import DeferredMapping, deferred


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


def test_a_deferred_mapping_imports_a_value_s_module_when_it_is_looked_up(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "wb_mapping_probe_a.py").write_text("class A:\n    pass\n")
    (tmp_path / "wb_mapping_probe_b.py").write_text("class B:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in ("wb_mapping_probe_a", "wb_mapping_probe_b"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    classes: DeferredMapping[str, type] = DeferredMapping({"a": "wb_mapping_probe_a:A",
                                                           "b": "wb_mapping_probe_b:B"})
    assert (list(classes), len(classes), "a" in classes, "c" in classes) == (["a", "b"], 2, True, False)
    assert "wb_mapping_probe_a" not in sys.modules
    assert classes["a"].__name__ == "A"
    assert classes["a"] is sys.modules["wb_mapping_probe_a"].A
    assert "wb_mapping_probe_b" not in sys.modules
    with pytest.raises(KeyError):
        classes["c"]
