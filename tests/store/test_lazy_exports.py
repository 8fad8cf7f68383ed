"""``workbench.store`` exports its names lazily: each is its submodule's object, loaded on first use."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

import workbench.store as store_package
from workbench.store import Store


def test_every_exported_name_is_its_submodules_object() -> None:
    homes = store_package._HOME
    assert sorted(homes) == sorted(store_package.__all__)
    for name in store_package.__all__:
        module = importlib.import_module(f"workbench.store.{homes[name]}")
        assert getattr(store_package, name) is getattr(module, name)
    assert set(store_package.__all__) <= set(dir(store_package))


def test_an_unknown_name_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="has no attribute 'no_such_table'"):
        _ = store_package.no_such_table  # type: ignore[attr-defined]


def test_the_label_log_model_registry_and_evaluations_are_made_once_on_first_use(tmp_path: Path) -> None:
    store = Store.open(tmp_path / "store", create=True)
    before = sorted(p.name for p in store.root.rglob("*"))
    assert store.labels is store.labels
    assert store.models is store.models
    assert store.evaluations is store.evaluations
    assert (store.labels.path, store.labels.readonly) == (store.root / "labels.sqlite", False)
    assert sorted(p.name for p in store.root.rglob("*")) == before  # making them touches no file
    assert Store.open(store.root, readonly=True).models.readonly


def test_opening_a_store_leaves_labels_models_checks_and_views_out() -> None:
    code = ("import json, sys, tempfile\nfrom pathlib import Path\nfrom workbench.store import Store\n"
            "Store.open(Path(tempfile.mkdtemp()) / 's', create=True)\n"
            "print(json.dumps([m for m in sys.modules if m.startswith('workbench.store.')]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    loaded = set(json.loads(out))
    assert loaded.isdisjoint({"workbench.store.labels", "workbench.store.models", "workbench.store.check",
                              "workbench.store.views", "workbench.store.evaluations", "workbench.store.runs"})
    assert "workbench.store.store" in loaded
