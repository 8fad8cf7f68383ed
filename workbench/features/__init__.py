"""features: pure perception kernels (normals, ground, clusters, ellipsoid, surface, VPP, push events)."""

__all__: list[str] = []
