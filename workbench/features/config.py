"""All perception hyperparameters in one frozen config, with the study's values as defaults.

``FeatureConfig()`` is the ``"paper"`` profile: the values of the paper's hyperparameter table plus
this workbench's choices where the paper is silent (each documented on its field).
``PROFILES["study-code"]`` reproduces the study's published ROS 2 code instead (the
srge-erau/rock-push-affordance nodes): 5 cm voxels, cosine 0.88, normal radius 0.5 m, 30 neighbours
(exact k-NN), DBSCAN eps 0.15 m with 15 points, box margin factor 1.3, theta against the forward
axis from the mean surface normal, the 2 m forward crop, no height refinement, and the analysis
script's delta = 0.1 on volume x 1e4 and shape (RMS) x 1e12.

Every value is checked on construction; a bad one raises :class:`~workbench.core.errors.ConfigError`
naming the parameter, the value and the allowed range (``'cluster.eps_m' must be a float in
(0, inf); got -1``). Configs load from the ``[features]`` table of a TOML file with
:func:`workbench.core.config.load_config`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

from workbench.core.errors import ConfigError
from workbench.core.params import Interval, OneOf, validate_dataclass
from workbench.features.normals import NormalMethod, NormalOrientation
from workbench.features.robot import RobotProfile
from workbench.features.surface import ThetaReference

__all__ = ["PROFILES", "ClusterConfig", "CropConfig", "FeatureConfig", "GroundConfig", "NormalsConfig",
           "ShapeFeature", "SurfaceConfig", "SurfaceNormal", "TargetConfig", "VppConfig"]

SurfaceNormal = Literal["robust", "plane", "mean"]
ShapeFeature = Literal["shape_score", "shape_rms"]

_POS = Interval(float, 0, None, closed="neither")
_NONNEG = Interval(float, 0, None, closed="left")
_ANY = Interval(float, None, None)


def _check_order(prefix: str, low_name: str, low: float, high_name: str, high: float) -> None:
    if not low < high:
        lo, hi = prefix + low_name, prefix + high_name
        raise ConfigError(f"{lo!r} must be below {hi!r}; got {low!r} and {high!r}")


@dataclass(frozen=True)
class CropConfig:
    """Range limits (metres, robot frame) of the points kept; the rest never enter the pipeline.
    The default keeps 4 m ahead (the study's rocks are 1 to 3 m away; beyond 4 m stereo depth noise
    exceeds 4 cm), 2.5 m to each side and 2 m above and below the robot origin (20 degree slopes)."""

    x_min_m: float = 0.0
    x_max_m: float = 4.0
    y_min_m: float = -2.5
    y_max_m: float = 2.5
    z_min_m: float = -2.0
    z_max_m: float = 2.0

    def __post_init__(self) -> None:
        validate_dataclass(self, dict.fromkeys(("x_min_m", "x_max_m", "y_min_m", "y_max_m", "z_min_m",
                                                "z_max_m"), _ANY), prefix="crop.")
        for axis in "xyz":
            _check_order("crop.", f"{axis}_min_m", getattr(self, f"{axis}_min_m"), f"{axis}_max_m",
                         getattr(self, f"{axis}_max_m"))


@dataclass(frozen=True)
class NormalsConfig:
    """Normal estimation: ``k`` nearest neighbours within ``radius_m`` (the paper's 30 and 0.2 m).
    ``method="grid"`` (default) stands for that neighbourhood with a block of voxel cells: about 20
    times faster than the exact ``"knn"`` on the same voxel cloud (about 2 against 44 ms at 9000
    voxels) with 99.7 % of the ground labels equal. ``cell_m`` is the grid cell when voxel downsampling is off
    (with it on, the cell is the voxel). ``orient`` points normals up (+z) or towards the sensor."""

    k: int = 30
    radius_m: float = 0.2
    method: NormalMethod = "grid"
    cell_m: float = 0.03
    orient: NormalOrientation = "up"

    def __post_init__(self) -> None:
        validate_dataclass(self, {"k": Interval(int, 3, None), "radius_m": _POS, "cell_m": _POS,
                                  "method": OneOf(("grid", "knn")), "orient": OneOf(("up", "sensor"))},
                           prefix="normals.")


@dataclass(frozen=True)
class GroundConfig:
    """Ground test ``|cos(normal, median normal)| >= cos_threshold`` (the paper's 0.85).

    ``refine`` (this workbench's addition, on by default): around each cluster the height above the
    local ground decides membership, with ``refine_height_m`` the threshold and ``ring_m`` the width
    of the ground ring that sets the local level. Without it a flat rock top counts as ground and the
    ground at a rock's foot as rock (the tests measure both)."""

    cos_threshold: float = 0.85
    refine: bool = True
    refine_height_m: float = 0.005
    ring_m: float = 0.3

    def __post_init__(self) -> None:
        validate_dataclass(self, {"cos_threshold": Interval(float, 0, 1, closed="right"),
                                  "refine": OneOf((True, False)), "refine_height_m": _NONNEG,
                                  "ring_m": _POS}, prefix="ground.")


@dataclass(frozen=True)
class ClusterConfig:
    """DBSCAN on the non-ground points: neighbourhood ``eps_m`` and ``min_points`` (paper: 0.5 m, 5)."""

    eps_m: float = 0.5
    min_points: int = 5

    def __post_init__(self) -> None:
        validate_dataclass(self, {"eps_m": _POS, "min_points": Interval(int, 1, None)}, prefix="cluster.")


@dataclass(frozen=True)
class SurfaceConfig:
    """The surface S_j: ground points in the box footprint scaled by ``scale`` (paper: 1.5) and not
    below the scaled box's floor. ``normal`` is how its normal is taken: ``"robust"`` (default) the
    least-squares plane through the surface points refitted without outliers (points more than
    ``max(inlier_m, 3 MAD)`` off the plane; see
    :func:`~workbench.features.surface.robust_plane_normal`), ``"plane"`` the plain least-squares
    plane, ``"mean"`` the mean of their normals (the paper's wording). The mean is biased: the normals
    of ground next to a rock straddle the rock and tilt by up to the ground threshold (32 degrees);
    over the tests' slopes it is off by 4 degrees on average and up to 10, the plane by 0.04 on
    average and at most 0.25 (100k-point frames).

    Small rocks seen from afar have few ground points in a 1.5 times footprint, and a plane through
    a handful of noisy points, or through a thin strip along the rock's front edge, tilts anywhere:
    on the 90-run simulated demo campaign 23 % of target frames were more than 5 degrees off the true
    slope (error std 13 degrees), nearly all with under 30 surface points. So the footprint grows (by
    1.25 times a step, up to ``max_scale``) until it holds ``min_points`` points; they must span at
    least ``min_spread_m`` (standard deviation across their second principal axis), else the frame's
    ground normal stands in (``n_surface = 0``). ``max_scale = scale`` turns the growth off. Measured
    on that campaign (frames more than 5 degrees off, error std): no growth 8.7 %, 2.7 degrees; 30
    points up to 3 times 4.7 %, 2.2; 60 points 2.5 %, 1.5; 100 points up to 4 times (default) 1.1 %,
    1.1 degrees, and the per-run mean slope correlates with the truth at 0.99 (0.60 before).
    ``theta_reference``: see :func:`~workbench.features.surface.surface_normal_angles`."""

    scale: float = 1.5
    normal: SurfaceNormal = "robust"
    theta_reference: ThetaReference = "horizontal"
    min_points: int = 100
    min_spread_m: float = 0.02
    max_scale: float = 4.0
    inlier_m: float = 0.02

    def __post_init__(self) -> None:
        validate_dataclass(self, {"scale": Interval(float, 1, None),
                                  "normal": OneOf(("robust", "plane", "mean")),
                                  "theta_reference": OneOf(("horizontal", "displacement", "forward")),
                                  "min_points": Interval(int, 3, None), "min_spread_m": _NONNEG,
                                  "max_scale": Interval(float, 1, None), "inlier_m": _POS},
                           prefix="surface.")
        if self.max_scale < self.scale:
            raise ConfigError(f"'surface.max_scale' ({self.max_scale}) must not be below 'surface.scale' "
                              f"({self.scale})")


@dataclass(frozen=True)
class VppConfig:
    """VPP score and classes (see :mod:`workbench.features.vpp`).

    ``g = delta / (V' E') (1 - theta / pi)`` with ``V' = volume_scale * volume_m3`` and
    ``E' = shape_scale * E``, E being the column named by ``shape_feature`` (the model's shape feature
    too). ``delta = 0`` (default) means: derive it from the robot profile as its pushable box volume
    times ``shape_ref``, the invariant shape score of a typical rock (0.12: irregular convex rocks
    score 0.12 to 0.13 in the tests, boxes 0.13, ellipsoids 0.01), so a typical rock of the pushable
    volume on flat ground gets g_raw = 1/2, g = 1/3: just pushable. Classes: S at g <= ``t_low``,
    O at g >= ``t_high``."""

    t_low: float = 0.3
    t_high: float = 0.8
    delta: float = 0.0
    shape_ref: float = 0.12
    shape_feature: ShapeFeature = "shape_score"
    volume_scale: float = 1.0
    shape_scale: float = 1.0

    def __post_init__(self) -> None:
        unit = Interval(float, 0, 1, closed="neither")
        validate_dataclass(self, {"t_low": unit, "t_high": unit, "delta": _NONNEG, "shape_ref": _POS,
                                  "shape_feature": OneOf(("shape_score", "shape_rms")),
                                  "volume_scale": _POS, "shape_scale": _POS}, prefix="vpp.")
        _check_order("vpp.", "t_low", self.t_low, "t_high", self.t_high)


@dataclass(frozen=True)
class TargetConfig:
    """The target is the nearest obstacle inside a forward corridor ``corridor_width_m`` wide
    (about twice the Go2's body width, where the arm can reach) within ``max_range_m``."""

    corridor_width_m: float = 0.8
    max_range_m: float = 3.0

    def __post_init__(self) -> None:
        validate_dataclass(self, {"corridor_width_m": _POS, "max_range_m": _POS}, prefix="target.")


@dataclass(frozen=True)
class FeatureConfig:
    """Every hyperparameter of :func:`~workbench.features.frame.compute_frame_features`.

    ``voxel_m``: side of the voxel filter in metres (0 turns it off). Default 0.03 m, not the study's
    0.05 m: normals use about k = 30 voxels, which on 5 cm voxels span some 25 cm, more than the
    study's smallest rocks (10 to 15 cm); their normals then look like ground and those rocks are
    never detected: in the tests' ranking frames (six study sizes, 1 to 3 m, slopes up to 15
    degrees) 45 of 120 rocks are missed and 3 of 20 frames rank correctly at 0.05 m, 16 missed and
    10 of 20 at 0.04 m, none missed and 19 of 20 at 0.03 m. At 100k points a frame costs about 8 ms
    at 0.03 m against 6 ms at 0.05 m (28 against 20 ms before the kernels were compiled)."""

    voxel_m: float = 0.03
    crop: CropConfig = field(default_factory=CropConfig)
    normals: NormalsConfig = field(default_factory=NormalsConfig)
    ground: GroundConfig = field(default_factory=GroundConfig)
    cluster: ClusterConfig = field(default_factory=ClusterConfig)
    surface: SurfaceConfig = field(default_factory=SurfaceConfig)
    vpp: VppConfig = field(default_factory=VppConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    robot: RobotProfile = field(default_factory=RobotProfile)

    def __post_init__(self) -> None:
        validate_dataclass(self, {"voxel_m": _NONNEG})

    @property
    def delta(self) -> float:
        """The VPP capability constant in use (``vpp.delta`` or the robot-derived default)."""
        if self.vpp.delta > 0:
            return self.vpp.delta
        return self.robot.pushable_box_volume_m3 * self.vpp.shape_ref


def _study_code() -> FeatureConfig:
    paper = FeatureConfig()
    return replace(
        paper,
        voxel_m=0.05,
        crop=replace(paper.crop, x_max_m=2.0),
        normals=replace(paper.normals, k=30, radius_m=0.5, method="knn"),
        ground=replace(paper.ground, cos_threshold=0.88, refine=False),
        cluster=ClusterConfig(eps_m=0.15, min_points=15),
        surface=SurfaceConfig(scale=1.3, normal="mean", theta_reference="forward", min_points=3,
                              min_spread_m=0.0, max_scale=1.3),
        vpp=replace(paper.vpp, delta=0.1, shape_feature="shape_rms", volume_scale=1e4, shape_scale=1e12),
    )


#: Named configurations: ``"paper"`` (the default) and ``"study-code"`` (the published code's values).
PROFILES: dict[str, FeatureConfig] = {"paper": FeatureConfig(), "study-code": _study_code()}
