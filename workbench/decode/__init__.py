"""decode: raw message bytes -> typed records (PointCloud, Wrench, Transform, Pose)."""

from workbench.decode.records import PointCloud, Pose, TimeSource, Transform, Wrench

__all__ = ["PointCloud", "Pose", "TimeSource", "Transform", "Wrench"]
