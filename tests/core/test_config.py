"""The TOML config loader: one file, one table per layer, frozen dataclasses with checked keys."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pytest

from workbench.core import ConfigError, load_config


@dataclass(frozen=True)
class Inner:
    k: int = 30
    radius_m: float = 0.2


@dataclass(frozen=True)
class Outer:
    voxel_m: float = 0.03
    inner: Inner = field(default_factory=Inner)
    names: tuple[str, ...] = ()


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "workbench.toml"
    path.write_text(text)
    return path


def test_each_layer_reads_its_own_table_of_one_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "[ingest]\nbatch_rows = 5\n[features]\nvoxel_m = 0.05\n"
                            "[features.inner]\nk = 12\n")
    cfg = load_config(Outer, path, section="features")
    assert cfg == Outer(voxel_m=0.05, inner=Inner(k=12))
    assert load_config(Outer, path, section="frames") == Outer()


def test_a_misspelt_table_is_an_error_that_lists_the_tables(tmp_path: Path) -> None:
    path = _write(tmp_path, "[featurs]\nvoxel_m = 0.05\n")
    with pytest.raises(ConfigError, match=r"workbench.toml: unknown section \[featurs\] \(sections: ingest"):
        load_config(Outer, path, section="features")


def test_an_unknown_key_is_named_with_its_table(tmp_path: Path) -> None:
    path = _write(tmp_path, "[features.inner]\nkk = 3\n")
    with pytest.raises(ConfigError, match=r"unknown key 'features.inner.kk' \(allowed: k, radius_m\)"):
        load_config(Outer, path, section="features")


def test_file_keys_override_a_base_profile_one_by_one(tmp_path: Path) -> None:
    profile = Outer(voxel_m=0.05, inner=Inner(k=15, radius_m=0.5), names=("a",))
    path = _write(tmp_path, "[features.inner]\nk = 40\n")
    assert load_config(Outer, path, section="features", base=profile) == Outer(
        voxel_m=0.05, inner=Inner(k=40, radius_m=0.5), names=("a",))
    assert load_config(Outer, None, section="features", base=profile) == profile


def test_overrides_apply_last_and_may_be_dotted(tmp_path: Path) -> None:
    path = _write(tmp_path, "[features]\nvoxel_m = 0.05\n")
    cfg = load_config(Outer, path, {"inner.k": 7, "voxel_m": None}, section="features")
    assert cfg == Outer(voxel_m=0.05, inner=Inner(k=7))
