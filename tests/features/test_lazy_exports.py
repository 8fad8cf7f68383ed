"""``workbench.features`` exports its names lazily: each is its submodule's object, loaded on first use."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

import workbench.features as features


def test_every_exported_name_is_its_submodules_object() -> None:
    homes = features._HOME
    assert sorted(homes) == sorted(features.__all__)
    for name in features.__all__:
        module = importlib.import_module(f"workbench.features.{homes[name]}")
        assert getattr(features, name) is getattr(module, name)
    assert set(features.__all__) <= set(dir(features))


def test_an_unknown_name_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="has no attribute 'no_such_kernel'"):
        _ = features.no_such_kernel  # type: ignore[attr-defined]


def test_importing_one_kernel_leaves_the_others_out() -> None:
    code = ("import sys\nfrom workbench.features import viewing_copy\n"
            "print(sorted(m for m in sys.modules if m.startswith('workbench.features.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "['workbench.features.pointcloud']"
