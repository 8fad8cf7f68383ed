"""The simulator's rocks: low-poly convex hulls with a flattened underside (they rest on slopes;
ellipsoids and many-point hulls roll away, TWIN.md), one shape per rock of the table and campaign.
"""

from __future__ import annotations

import numpy as np

from workbench.sim.config import RockConfig
from workbench.twin import RockClass, RockShape, hull_rock

__all__ = ["make_rock"]


def make_rock(rock: RockClass, cfg: RockConfig, rng: np.random.Generator) -> RockShape:
    """The low-poly hull of one rock of the table, drawn from ``rng``.

    Points: ``n_points`` jittered, evenly spread directions with radial jitter, cut flat at
    ``-flatten`` radii (at least three points on the cut, so the underside is a face); the template
    is resized to the volume of a sphere of diameter ``template_size_m``, then scaled by
    ``rock.scale``. The hull volume, hence the implied density the config checks, does not depend
    on the draw.
    """
    radius = cfg.template_size_m / 2.0
    n = int(rng.integers(cfg.n_points[0], cfg.n_points[1] + 1))
    # Fibonacci directions (even coverage: the hull volume varies little) jittered and turned at random.
    k = np.arange(n) + 0.5
    polar = np.arccos(1.0 - 2.0 * k / n)
    azimuth = np.pi * (1.0 + np.sqrt(5.0)) * k
    directions = np.column_stack([np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth),
                                  np.cos(polar)])
    directions += rng.normal(scale=0.6 / np.sqrt(n), size=(n, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    yaw = rng.uniform(0, 2 * np.pi)
    c, s = np.cos(yaw), np.sin(yaw)
    directions = directions @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T
    radii = radius * (1.0 + cfg.radial_jitter * rng.uniform(-1.0, 1.0, size=n))
    pts = directions * radii[:, None]
    floor = -cfg.flatten * radius
    pts[:, 2] = np.maximum(pts[:, 2], floor)
    on_floor = int(np.count_nonzero(pts[:, 2] <= floor + 1e-12))
    if on_floor < 3:
        angles = rng.uniform(0, 2 * np.pi) + np.arange(3 - on_floor) * 2 * np.pi / 3
        ring = radius * np.sqrt(max(1.0 - cfg.flatten**2, 0.05)) * 0.8
        extra = np.column_stack([ring * np.cos(angles), ring * np.sin(angles), np.full(len(angles), floor)])
        pts = np.vstack([pts, extra])
    template_volume = hull_rock(f"{rock.name}_template", pts, rock.mass_kg).volume_m3
    pts *= (cfg.template_volume_m3 / template_volume) ** (1.0 / 3.0)
    pts *= np.asarray(rock.scale, dtype=np.float64)
    return hull_rock(rock.name, pts, rock.mass_kg)
