"""sim: MuJoCo simulation of whole pushing campaigns, written as real bags.

Library API (the CLI's ``workbench simulate`` / ``workbench demo`` wrap it):

- :class:`SimConfig` (and its nested configs): every parameter, with documented defaults;
- :func:`simulate_experiment` ``(config, seed, index) -> ExperimentResult``: one run in memory;
- :func:`write_experiment` ``(result, out_dir, fmt) -> Path``: a real bag plus ``<name>.truth.json``;
- :func:`simulate_campaign` ``(n_runs, out_dir, fmt, seed, config, jobs) -> list[Path]``;
- :func:`truth_height_map` ``(truth) -> HeightMap``: a run's terrain again, from its sidecar.

The twin itself (:class:`~workbench.twin.PushTwin`, grounds, rock shapes, the push plan, the physics
and arm parameters) is :mod:`workbench.twin`, which replays share; the simulator adds the campaign:
terrain and rock generation, the camera, the experiment's timeline and the bag writers.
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
    TERRAIN_CLASSES,
    ApproachConfig,
    CameraConfig,
    CampaignConfig,
    FtSensorConfig,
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
    truth_height_map,
)
from workbench.sim.rock import make_rock
from workbench.sim.terrain import fit_ground_plane, generate_height_map

__all__ = [
    "BAG_FORMATS",
    "CAMPAIGN_FILE",
    "FRAME_BASE",
    "FRAME_CAMERA",
    "FRAME_FT",
    "FRAME_ODOM",
    "TERRAIN_CLASSES",
    "TOPIC_CLOUD",
    "TOPIC_EE_POSE",
    "TOPIC_TF",
    "TOPIC_TF_STATIC",
    "TOPIC_WRENCH",
    "TRUTH_KEY",
    "TRUTH_SCHEMA",
    "ApproachConfig",
    "BagFormatName",
    "CameraConfig",
    "CampaignConfig",
    "CloudFrame",
    "ExperimentResult",
    "FtSensorConfig",
    "RockConfig",
    "SimConfig",
    "TerrainClass",
    "TerrainConfig",
    "WrenchSeries",
    "bag_path",
    "campaign_height_map",
    "campaign_rock",
    "classify_slope",
    "depth_sigma_m",
    "fit_ground_plane",
    "generate_height_map",
    "make_rock",
    "optical_rotation",
    "pixel_rays",
    "plan_run",
    "render_cloud",
    "run_name",
    "simulate_campaign",
    "simulate_experiment",
    "truth_height_map",
    "truth_path",
    "write_experiment",
]
