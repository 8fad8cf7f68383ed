"""Height maps: a square grid of ground heights in the world frame, the twin's terrain.

Row order: ``heights_m[i, j]`` is the height at ``x = x0 + j * cell_m``, ``y = y0 + i * cell_m``, so
row 0 is the lowest y ("bottom row first"). That is the order of ``MjModel.hfield_data``; MJCF's
``<hfield elevation=...>`` lists rows top first, which is why the scene never passes heights through
XML and writes ``hfield_data`` directly (see :mod:`workbench.twin.scene`). The campaign simulator
generates them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["HeightMap"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class HeightMap:
    """A square height map in the world frame (z up), bottom row first.

    ``heights_m`` has shape (n, n); the grid spans ``[-size_m / 2, size_m / 2]`` in x and y.
    ``features`` lists the hills (positive ``amplitude_m``) and pits (negative) as
    ``(x_m, y_m, sigma_m, amplitude_m)``.
    """

    heights_m: FloatArray
    size_m: float
    seed: int
    features: tuple[tuple[float, float, float, float], ...]

    @property
    def n(self) -> int:
        return int(self.heights_m.shape[0])

    @property
    def cell_m(self) -> float:
        return self.size_m / (self.n - 1)

    @property
    def origin_m(self) -> float:
        """World x (and y) of column (row) 0."""
        return -self.size_m / 2.0

    def axis_m(self) -> FloatArray:
        """Grid coordinates (n,) shared by x (columns) and y (rows)."""
        return np.linspace(-self.size_m / 2.0, self.size_m / 2.0, self.n)

    def height_at(self, x_m: npt.ArrayLike, y_m: npt.ArrayLike) -> FloatArray:
        """Bilinear height at world points (any matching shapes); points outside are clamped."""
        x = np.asarray(x_m, dtype=np.float64)
        y = np.asarray(y_m, dtype=np.float64)
        fx = np.clip((x - self.origin_m) / self.cell_m, 0.0, self.n - 1.000001)
        fy = np.clip((y - self.origin_m) / self.cell_m, 0.0, self.n - 1.000001)
        j = np.floor(fx).astype(np.intp)
        i = np.floor(fy).astype(np.intp)
        tx = fx - j
        ty = fy - i
        h = self.heights_m
        return np.asarray((h[i, j] * (1 - tx) * (1 - ty) + h[i, j + 1] * tx * (1 - ty)
                           + h[i + 1, j] * (1 - tx) * ty + h[i + 1, j + 1] * tx * ty), dtype=np.float64)

    def slope_deg(self) -> FloatArray:
        """Slope angle of every grid point (n, n) in degrees, from central differences."""
        gy, gx = np.gradient(self.heights_m, self.cell_m)
        return np.asarray(np.degrees(np.arctan(np.hypot(gx, gy))), dtype=np.float64)
