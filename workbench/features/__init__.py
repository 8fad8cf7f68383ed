"""features: pure perception kernels (normals, ground, clusters, ellipsoid, surface, VPP).

Arrays in, arrays or frozen dataclasses out; no file access, no printing. The entry point is
:func:`compute_frame_features` with a :class:`FeatureConfig` (``PROFILES["paper"]`` by default); the
stages are public kernels in their own modules. Their inner loops are compiled with numba on first
use (a private module, imported only then; see :func:`load_compiled_kernels`). Each name is imported
from its submodule when first used (``from workbench.features import viewing_copy`` loads
``pointcloud`` alone): a command that needs one kernel does not pay for the others.
"""

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from workbench.features.box import Box, bounding_box
    from workbench.features.clusters import cluster_obstacles, refine_by_height
    from workbench.features.config import (
        PROFILES,
        ClusterConfig,
        CropConfig,
        FeatureConfig,
        GroundConfig,
        NormalsConfig,
        SurfaceConfig,
        TargetConfig,
        VppConfig,
    )
    from workbench.features.ellipsoid import EllipsoidFit, fit_ellipsoid
    from workbench.features.frame import (
        LABEL_GROUND,
        LABEL_OUTSIDE,
        LABEL_REJECTED,
        FrameFeatures,
        ObstacleFeatures,
        compute_frame_features,
        load_compiled_kernels,
    )
    from workbench.features.ground import GroundSegmentation, ground_normal, segment_ground
    from workbench.features.normals import estimate_normals, smallest_eigenvectors
    from workbench.features.pointcloud import (
        VoxelGrid,
        as_points,
        crop_points,
        rigid_parts,
        rigid_transform,
        viewing_copy,
        voxel_downsample,
    )
    from workbench.features.push import (
        PushConfig,
        PushDetection,
        PushEvent,
        PushOutcome,
        detect_pushes,
        moving_average,
    )
    from workbench.features.robot import RobotProfile
    from workbench.features.surface import (
        SurfaceAngles,
        mean_normal,
        plane_normal,
        robust_plane_normal,
        surface_normal_angles,
        surface_points,
    )
    from workbench.features.vpp import select_target, vpp_class, vpp_score

_SUBMODULES: dict[str, tuple[str, ...]] = {
    "box": ("Box", "bounding_box"),
    "clusters": ("cluster_obstacles", "refine_by_height"),
    "config": (
        "PROFILES", "ClusterConfig", "CropConfig", "FeatureConfig", "GroundConfig", "NormalsConfig",
        "SurfaceConfig", "TargetConfig", "VppConfig",
    ),
    "ellipsoid": ("EllipsoidFit", "fit_ellipsoid"),
    "frame": (
        "LABEL_GROUND", "LABEL_OUTSIDE", "LABEL_REJECTED", "FrameFeatures", "ObstacleFeatures",
        "compute_frame_features", "load_compiled_kernels",
    ),
    "ground": ("GroundSegmentation", "ground_normal", "segment_ground"),
    "normals": ("estimate_normals", "smallest_eigenvectors"),
    "pointcloud": (
        "VoxelGrid", "as_points", "crop_points", "rigid_parts", "rigid_transform", "viewing_copy",
        "voxel_downsample",
    ),
    "push": ("PushConfig", "PushDetection", "PushEvent", "PushOutcome", "detect_pushes", "moving_average"),
    "robot": ("RobotProfile",),
    "surface": (
        "SurfaceAngles", "mean_normal", "plane_normal", "robust_plane_normal", "surface_normal_angles",
        "surface_points",
    ),
    "vpp": ("select_target", "vpp_class", "vpp_score"),
}
"""Each public name's submodule: ``workbench.features`` imports a submodule when one of its names is
first used, so that ``from workbench.features import viewing_copy`` (ingest) leaves the rest out."""

_HOME = {name: module for module, names in _SUBMODULES.items() for name in names}


def __getattr__(name: str) -> Any:
    module = _HOME.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_HOME])


__all__ = [
    "LABEL_GROUND",
    "LABEL_OUTSIDE",
    "LABEL_REJECTED",
    "PROFILES",
    "Box",
    "ClusterConfig",
    "CropConfig",
    "EllipsoidFit",
    "FeatureConfig",
    "FrameFeatures",
    "GroundConfig",
    "GroundSegmentation",
    "NormalsConfig",
    "ObstacleFeatures",
    "PushConfig",
    "PushDetection",
    "PushEvent",
    "PushOutcome",
    "RobotProfile",
    "SurfaceAngles",
    "SurfaceConfig",
    "TargetConfig",
    "VoxelGrid",
    "VppConfig",
    "as_points",
    "bounding_box",
    "cluster_obstacles",
    "compute_frame_features",
    "crop_points",
    "detect_pushes",
    "estimate_normals",
    "fit_ellipsoid",
    "ground_normal",
    "load_compiled_kernels",
    "mean_normal",
    "moving_average",
    "plane_normal",
    "refine_by_height",
    "rigid_parts",
    "rigid_transform",
    "robust_plane_normal",
    "segment_ground",
    "select_target",
    "smallest_eigenvectors",
    "surface_normal_angles",
    "surface_points",
    "viewing_copy",
    "voxel_downsample",
    "vpp_class",
    "vpp_score",
]
