"""Rock shapes of the twin: convex hulls of points (the simulator's low-poly rocks, a replay's rock
closed down to the ground) and boxes for physics checks.

Vertices are in the rock frame with the origin at the hull's volume centroid; faces are triangles
wound counter-clockwise seen from outside. The mass is always given, never derived from a density.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.spatial import ConvexHull, QhullError

from workbench.core import SimError

__all__ = ["RockShape", "box_rock", "hull_rock"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int32]


@dataclass(frozen=True)
class RockShape:
    """A convex rock: ``vertices_m`` (n, 3) about the centroid, ``faces`` (k, 3), ``mass_kg``.

    ``box_half_m`` is set for exact boxes (simulated as MuJoCo boxes rather than meshes).
    """

    name: str
    vertices_m: FloatArray
    faces: IntArray
    mass_kg: float
    volume_m3: float
    box_half_m: tuple[float, float, float] | None = None

    @property
    def density_kg_m3(self) -> float:
        return self.mass_kg / self.volume_m3

    @property
    def extent_m(self) -> tuple[float, float, float]:
        ext = self.vertices_m.max(axis=0) - self.vertices_m.min(axis=0)
        return float(ext[0]), float(ext[1]), float(ext[2])

    @property
    def radius_m(self) -> float:
        """Largest distance of a vertex from the centroid."""
        return float(np.linalg.norm(self.vertices_m, axis=1).max())


def _hull(points: FloatArray, what: str) -> tuple[FloatArray, IntArray, float]:
    """Convex hull of ``points``: (vertices about the centroid, outward faces, volume)."""
    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError) as err:
        raise SimError(f"{what}: cannot build a convex hull of {len(points)} points ({err})") from err
    keep = hull.vertices
    remap = -np.ones(len(points), dtype=np.intp)
    remap[keep] = np.arange(len(keep))
    verts = points[keep]
    faces = remap[hull.simplices]
    inner = verts.mean(axis=0)
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    normal = np.cross(b - a, c - a)
    flip = np.einsum("ij,ij->i", normal, a - inner) < 0
    faces[flip] = faces[flip][:, [0, 2, 1]]
    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    tet_vol = np.einsum("ij,ij->i", a - inner, np.cross(b - inner, c - inner)) / 6.0
    volume = float(tet_vol.sum())
    if volume <= 0:
        raise SimError(f"{what}: the hull of {len(points)} points has no volume")
    # each tetrahedron (inner, a, b, c) weighs in with its volume at its own centroid
    centroid = (tet_vol[:, None] * (a + b + c + inner) / 4.0).sum(axis=0) / volume
    return np.ascontiguousarray(verts - centroid), faces.astype(np.int32), volume


def hull_rock(name: str, points_m: npt.ArrayLike, mass_kg: float) -> RockShape:
    """A rock that is the convex hull of ``points_m`` (n, 3), re-centred on the hull's centroid.

    Use for twins built from observed points; the caller keeps track of the centroid offset
    (``points.mean`` is not the centroid: compare against ``vertices_m``)."""
    pts = np.asarray(points_m, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise SimError(f"rock {name!r}: points must have shape (n, 3); got {pts.shape}")
    if mass_kg <= 0:
        raise SimError(f"rock {name!r}: mass must be positive; got {mass_kg}")
    verts, faces, volume = _hull(pts, f"rock {name!r}")
    return RockShape(name=name, vertices_m=verts, faces=faces, mass_kg=float(mass_kg), volume_m3=volume)


def box_rock(name: str, half_m: tuple[float, float, float], mass_kg: float) -> RockShape:
    """A box of half sizes ``half_m`` (simulated as an exact MuJoCo box)."""
    hx, hy, hz = (float(v) for v in half_m)
    corners = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    verts, faces, volume = _hull(corners, f"box {name!r}")
    return RockShape(name=name, vertices_m=verts, faces=faces, mass_kg=float(mass_kg), volume_m3=volume,
                     box_half_m=(hx, hy, hz))
