"""The features configuration: defaults, profiles, validation, TOML."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.core import ConfigError, config_hash, load_config
from workbench.features import (
    PROFILES,
    ClusterConfig,
    CropConfig,
    FeatureConfig,
    GroundConfig,
    NormalsConfig,
    VppConfig,
)


def test_the_defaults_are_the_paper_profile_with_the_paper_table_values() -> None:
    cfg = FeatureConfig()
    assert PROFILES["paper"] == cfg
    assert (cfg.normals.k, cfg.normals.radius_m, cfg.ground.cos_threshold) == (30, 0.2, 0.85)
    assert (cfg.cluster.eps_m, cfg.cluster.min_points, cfg.surface.scale) == (0.5, 5, 1.5)
    assert (cfg.vpp.t_low, cfg.vpp.t_high) == (0.3, 0.8)
    assert cfg.robot.max_arm_force_n == 20.0


def test_the_study_code_profile_has_the_published_code_values() -> None:
    cfg = PROFILES["study-code"]
    assert cfg.ground.cos_threshold == 0.88
    assert not cfg.ground.refine
    assert (cfg.normals.radius_m, cfg.normals.k, cfg.voxel_m) == (0.5, 30, 0.05)
    assert (cfg.cluster.eps_m, cfg.cluster.min_points) == (0.15, 15)
    assert (cfg.surface.scale, cfg.surface.theta_reference) == (1.3, "forward")
    assert cfg.delta == 0.1
    assert config_hash(cfg) != config_hash(FeatureConfig())


def test_delta_defaults_to_the_robot_pushable_volume_times_a_typical_shape_score() -> None:
    cfg = FeatureConfig()
    assert cfg.delta == pytest.approx(cfg.robot.pushable_box_volume_m3 * cfg.vpp.shape_ref)
    assert FeatureConfig(vpp=VppConfig(delta=0.25)).delta == 0.25


@pytest.mark.parametrize(("make", "message"), [
    (lambda: ClusterConfig(eps_m=-1), r"'cluster.eps_m' must be a float in \(0, inf\); got -1"),
    (lambda: ClusterConfig(min_points=0), r"'cluster.min_points' must be an int in \[1, inf\); got 0"),
    (lambda: GroundConfig(cos_threshold=1.5), r"'ground.cos_threshold' must be a float in \(0, 1\]; got 1.5"),
    (lambda: NormalsConfig(method="open3d"),  # type: ignore[arg-type]
     r"'normals.method' must be one of 'grid', 'knn'; got 'open3d'"),
    (lambda: VppConfig(t_low=0.9), r"'vpp.t_low' must be below 'vpp.t_high'; got 0.9 and 0.8"),
    (lambda: CropConfig(x_min_m=5.0), r"'crop.x_min_m' must be below 'crop.x_max_m'"),
    (lambda: FeatureConfig(voxel_m=-0.01), r"'voxel_m' must be a float in \[0, inf\); got -0.01"),
])
def test_bad_values_name_the_parameter_the_value_and_the_range(make: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        make()  # type: ignore[operator]


def test_configs_load_from_the_features_table_of_a_toml_file(tmp_path: Path) -> None:
    path = tmp_path / "wb.toml"
    path.write_text("[features]\nvoxel_m = 0.05\n[features.cluster]\neps_m = 0.3\n")
    cfg = load_config(FeatureConfig, path, section="features")
    assert (cfg.voxel_m, cfg.cluster.eps_m, cfg.cluster.min_points) == (0.05, 0.3, 5)
    path.write_text("[features.cluster]\neps_m = -2\n")
    with pytest.raises(ConfigError, match=r"wb.toml: 'cluster.eps_m' must be a float in \(0, inf\)"):
        load_config(FeatureConfig, path, section="features")
