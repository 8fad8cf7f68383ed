"""Terrain generation: fBm gradient noise with Gaussian hills and pits, sampled on a square grid as
a :class:`~workbench.twin.HeightMap` (bottom row first, like ``MjModel.hfield_data``), and local
ground planes fitted to it.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from workbench.sim.config import TerrainConfig
from workbench.twin import HeightMap

__all__ = ["fit_ground_plane", "generate_height_map"]

FloatArray = npt.NDArray[np.float64]


def fit_ground_plane(hmap: HeightMap, x_m: float, y_m: float, radius_m: float
                     ) -> tuple[float, tuple[float, float]]:
    """Least-squares plane z = h0 + gx (x - x_m) + gy (y - y_m) through the grid points within
    ``radius_m`` of (x_m, y_m). Returns (h0_m, (gx, gy)): height at the centre and gradient."""
    axis = hmap.axis_m()
    j0 = max(0, int(np.floor((x_m - radius_m - hmap.origin_m) / hmap.cell_m)))
    j1 = min(hmap.n, int(np.ceil((x_m + radius_m - hmap.origin_m) / hmap.cell_m)) + 1)
    i0 = max(0, int(np.floor((y_m - radius_m - hmap.origin_m) / hmap.cell_m)))
    i1 = min(hmap.n, int(np.ceil((y_m + radius_m - hmap.origin_m) / hmap.cell_m)) + 1)
    xx, yy = np.meshgrid(axis[j0:j1] - x_m, axis[i0:i1] - y_m)
    zz = hmap.heights_m[i0:i1, j0:j1]
    inside = xx**2 + yy**2 <= radius_m**2
    if int(inside.sum()) < 3:
        inside = np.ones_like(inside)
    design = np.column_stack([np.ones(int(inside.sum())), xx[inside], yy[inside]])
    coef, *_ = np.linalg.lstsq(design, zz[inside], rcond=None)
    return float(coef[0]), (float(coef[1]), float(coef[2]))


def _perlin(n: int, size_m: float, wavelength_m: float, rng: np.random.Generator) -> FloatArray:
    """One octave of 2-D gradient (Perlin) noise on an (n, n) grid, values roughly in [-1, 1]."""
    cells = max(1, int(np.ceil(size_m / wavelength_m)))
    angles = rng.uniform(0.0, 2.0 * np.pi, size=(cells + 2, cells + 2))
    grad = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    coord = np.linspace(0.0, size_m / wavelength_m, n)
    fx, fy = np.meshgrid(coord, coord)  # fx varies along columns (x), fy along rows (y)
    ix = np.floor(fx).astype(np.intp)
    iy = np.floor(fy).astype(np.intp)
    tx = fx - ix
    ty = fy - iy

    def corner(di: int, dj: int) -> FloatArray:
        g = grad[iy + di, ix + dj]
        return np.asarray(g[..., 0] * (tx - dj) + g[..., 1] * (ty - di), dtype=np.float64)

    def fade(t: FloatArray) -> FloatArray:
        return np.asarray(t * t * t * (t * (t * 6 - 15) + 10), dtype=np.float64)

    ux = fade(tx)
    uy = fade(ty)
    bottom = corner(0, 0) * (1 - ux) + corner(0, 1) * ux
    top = corner(1, 0) * (1 - ux) + corner(1, 1) * ux
    return np.asarray(bottom * (1 - uy) + top * uy, dtype=np.float64)


def generate_height_map(cfg: TerrainConfig, seed: int) -> HeightMap:
    """Height map for one campaign: fBm roughness of standard deviation ``cfg.roughness_m`` plus
    ``cfg.n_hills`` Gaussian hills and ``cfg.n_pits`` Gaussian pits at random places.

    Deterministic in (cfg, seed). Heights are in metres, the mean of the roughness is zero.
    """
    rng = np.random.default_rng([seed, 0x7E44A1])
    n = cfg.n_grid
    noise = np.zeros((n, n))
    amplitude = 1.0
    wavelength = cfg.base_wavelength_m
    for _ in range(cfg.octaves):
        noise += amplitude * _perlin(n, cfg.size_m, wavelength, rng)
        amplitude *= cfg.persistence
        wavelength /= 2.0
    noise -= noise.mean()
    std = float(noise.std())
    heights = noise * (cfg.roughness_m / std) if std > 0 else noise
    axis = np.linspace(-cfg.size_m / 2.0, cfg.size_m / 2.0, n)
    xx, yy = np.meshgrid(axis, axis)
    features: list[tuple[float, float, float, float]] = []
    placed: list[tuple[float, float]] = []
    kinds = [1.0] * cfg.n_hills + [-1.0] * cfg.n_pits
    for sign in kinds:
        for _ in range(1000):
            cx, cy = rng.uniform(-cfg.feature_extent_m, cfg.feature_extent_m, size=2)
            if all(np.hypot(cx - px, cy - py) >= cfg.feature_spacing_m for px, py in placed):
                break
        placed.append((float(cx), float(cy)))
        sigma = float(rng.uniform(*cfg.feature_sigma_m))
        amp = float(rng.uniform(*cfg.hill_height_m)) if sign > 0 else -float(rng.uniform(*cfg.pit_depth_m))
        heights = heights + amp * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2.0 * sigma**2))
        features.append((float(cx), float(cy), sigma, amp))
    return HeightMap(heights_m=np.ascontiguousarray(heights), size_m=cfg.size_m, seed=seed,
                     features=tuple(features))
