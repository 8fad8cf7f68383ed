"""features: pure perception kernels (normals, ground, clusters, ellipsoid, surface, VPP, push events).

Kernels take and return plain arrays or frozen dataclasses; they never read files or print.
"""

from workbench.features.pointcloud import VoxelGrid, as_points, crop_points, rigid_transform, voxel_downsample

__all__ = ["VoxelGrid", "as_points", "crop_points", "rigid_transform", "voxel_downsample"]
