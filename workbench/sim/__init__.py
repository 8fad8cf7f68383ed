"""sim: MuJoCo simulation of whole pushing campaigns, written as real bags.

Library API (the CLI's ``workbench simulate`` / ``workbench demo`` wrap it):

- :class:`SimConfig` (and its nested configs): every parameter, with documented defaults;
- :func:`simulate_experiment` ``(config, seed, index) -> ExperimentResult``: one run in memory;
- :func:`write_experiment` ``(result, out_dir, fmt) -> Path``: a real bag plus ``<name>.truth.json``;
- :func:`simulate_campaign` ``(n_runs, out_dir, fmt, seed, config, jobs) -> list[Path]``.

The twin itself (:class:`PushTwin`, grounds, rock shapes, the push plan) is public for replays.
"""

from workbench.sim.bagwriter import (
    BAG_FORMATS,
    TOPIC_CLOUD,
    TOPIC_EE_POSE,
    TOPIC_TF,
    TOPIC_TF_STATIC,
    TOPIC_WRENCH,
    TRUTH_KEY,
    BagFormatName,
    bag_path,
    truth_path,
    write_experiment,
)
from workbench.sim.camera import CloudFrame, depth_sigma_m, optical_rotation, pixel_rays, render_cloud
from workbench.sim.campaign import CAMPAIGN_FILE, simulate_campaign
from workbench.sim.config import (
    STUDY_ROCKS,
    TERRAIN_CLASSES,
    ApproachConfig,
    ArmConfig,
    CameraConfig,
    CampaignConfig,
    FtSensorConfig,
    PhysicsConfig,
    RockClass,
    RockConfig,
    SimConfig,
    TerrainClass,
    TerrainConfig,
)
from workbench.sim.experiment import (
    FRAME_BASE,
    FRAME_CAMERA,
    FRAME_FT,
    FRAME_ODOM,
    TRUTH_SCHEMA,
    ExperimentResult,
    WrenchSeries,
    campaign_height_map,
    campaign_rock,
    classify_slope,
    plan_run,
    run_name,
    simulate_experiment,
)
from workbench.sim.push import coulomb_push_force_n, plan_push_frame, push_axis, push_targets
from workbench.sim.rock import RockShape, box_rock, hull_rock, make_rock
from workbench.sim.scene import RAY_GROUPS, Ground, HeightFieldGround, PlaneGround, build_model, template_path
from workbench.sim.terrain import HeightMap, fit_ground_plane, generate_height_map
from workbench.sim.twin import PushFrame, PushTrace, PushTwin, SettleResult, matrix_to_quat, quat_to_matrix

__all__ = [
    "BAG_FORMATS",
    "CAMPAIGN_FILE",
    "FRAME_BASE",
    "FRAME_CAMERA",
    "FRAME_FT",
    "FRAME_ODOM",
    "RAY_GROUPS",
    "STUDY_ROCKS",
    "TERRAIN_CLASSES",
    "TOPIC_CLOUD",
    "TOPIC_EE_POSE",
    "TOPIC_TF",
    "TOPIC_TF_STATIC",
    "TOPIC_WRENCH",
    "TRUTH_KEY",
    "TRUTH_SCHEMA",
    "ApproachConfig",
    "ArmConfig",
    "BagFormatName",
    "CameraConfig",
    "CampaignConfig",
    "CloudFrame",
    "ExperimentResult",
    "FtSensorConfig",
    "Ground",
    "HeightFieldGround",
    "HeightMap",
    "PhysicsConfig",
    "PlaneGround",
    "PushFrame",
    "PushTrace",
    "PushTwin",
    "RockClass",
    "RockConfig",
    "RockShape",
    "SettleResult",
    "SimConfig",
    "TerrainClass",
    "TerrainConfig",
    "WrenchSeries",
    "bag_path",
    "box_rock",
    "build_model",
    "campaign_height_map",
    "campaign_rock",
    "classify_slope",
    "coulomb_push_force_n",
    "depth_sigma_m",
    "fit_ground_plane",
    "generate_height_map",
    "hull_rock",
    "make_rock",
    "matrix_to_quat",
    "optical_rotation",
    "pixel_rays",
    "plan_push_frame",
    "plan_run",
    "push_axis",
    "push_targets",
    "quat_to_matrix",
    "render_cloud",
    "run_name",
    "simulate_campaign",
    "simulate_experiment",
    "template_path",
    "truth_path",
    "write_experiment",
]
