"""One TOML file configures every command, and `workbench config`: the default file loads back to the
defaults, checks name the problem, the JSON Schema in schemas/config matches the code."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from workbench.app.config import load_ingest_config
from workbench.app.configfile import SECTION_CLASSES, check_config, config_schema, default_toml
from workbench.app.perception import load_perception_config
from workbench.core import SECTIONS, ConfigError
from workbench.features import PROFILES

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("profile", [None, "study-code"])
def test_the_printed_default_file_loads_back_to_exactly_the_defaults(tmp_path: Path,
                                                                    profile: str | None) -> None:
    path = tmp_path / "workbench.toml"
    path.write_text(default_toml(profile))
    loaded = check_config(path)
    expected = {name: cls() for name, cls in SECTION_CLASSES.items()}
    expected["features"] = PROFILES[profile or "paper"]
    assert loaded == expected


def test_every_table_of_the_file_is_described() -> None:
    assert tuple(SECTION_CLASSES) == SECTIONS
    assert set(config_schema()["properties"]) == set(SECTIONS)


def test_a_check_names_the_file_the_key_and_the_allowed_range(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[features.ground]\ncos_threshold = 1.5\n")
    with pytest.raises(ConfigError, match=r"bad.toml: .*cos_threshold.*1\.5"):
        check_config(path)


def test_the_cli_prints_one_table_and_checks_a_file_with_exit_status_2_on_errors(tmp_path: Path) -> None:
    exe = [str(Path(sys.executable).parent / "workbench")]
    out = subprocess.run([*exe, "config", "show", "--section", "push"], capture_output=True, text=True,
                         check=True)
    assert out.stdout.count("[push") >= 1
    assert "[features" not in out.stdout
    bad = tmp_path / "typo.toml"
    bad.write_text("[featurs]\nvoxel_m = 0.05\n")
    res = subprocess.run([*exe, "config", "check", str(bad)], capture_output=True, text=True, check=False)
    assert res.returncode == 2
    assert res.stderr.strip() == (f"workbench: error: {bad}: unknown section [featurs] (sections: "
                                  f"{', '.join(SECTIONS)})")
    assert "Traceback" not in res.stderr


def test_the_committed_config_schema_matches_the_code() -> None:
    committed = REPO / "schemas" / "config" / "config.v1.json"
    assert json.loads(committed.read_text()) == config_schema(), (
        "schemas/config drifted from the config classes: run `python -m workbench.app.configfile`")


def test_ingest_and_perception_read_their_tables_of_one_file(tmp_path: Path) -> None:
    path = tmp_path / "campaign.toml"
    path.write_text("[ingest]\nbatch_rows = 1000\n[features]\nvoxel_m = 0.04\n"
                    "[frames]\nrobot_frame = 'base'\n[model]\nsplit = 'random'\n")
    assert load_ingest_config(path).batch_rows == 1000
    cfg = load_perception_config(path)
    assert cfg.features.voxel_m == 0.04
    assert cfg.frames.robot_frame == "base"


def test_the_features_table_overrides_a_named_profile_key_by_key(tmp_path: Path) -> None:
    path = tmp_path / "campaign.toml"
    path.write_text("[features.cluster]\nmin_points = 9\n")
    study = PROFILES["study-code"]
    cfg = load_perception_config(path, "study-code").features
    assert cfg.cluster.min_points == 9
    assert cfg.cluster.eps_m == study.cluster.eps_m
    assert cfg.voxel_m == study.voxel_m
