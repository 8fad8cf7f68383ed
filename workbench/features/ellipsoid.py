"""Algebraic ellipsoid (quadric) fits: the study's shape feature E.

The quadric ``a x^2 + b y^2 + c z^2 + 2 d xy + 2 e xz + 2 f yz + 2 g x + 2 h y + 2 i z + j = 0`` has
10 coefficients; the fit minimises the algebraic residual ``|D w|`` over unit coefficient vectors
``w`` (the design matrix ``D`` has one row per point), whose answer is the right singular vector of
the smallest singular value of ``D``: one SVD, no iterations, no start point. (The study's code ran
``scipy.optimize.least_squares`` from all ones, which stops after a few evaluations on the way to the
trivial all-zero solution.)

Three residuals come out:

``rms``
    the study's feature: root-mean algebraic residual of that unit-norm fit on the raw robot-frame
    coordinates (metres). It depends on where the rock is and on its size (a quadric's residual
    scales like length squared), so it mixes distance and size into "shape".
``quadric_score``
    the same unit-norm fit on the points centred on their mean and divided by their RMS distance
    from it, with the cross terms weighted by sqrt(2) so the unit norm is the Frobenius norm of the
    quadric's matrix: invariant to translation, rotation and scale. But a general quadric (a
    hyperboloid, a pair of planes) fits the two or three visible faces of a box nearly as well as an
    ellipsoid fits an ellipsoid, so with stereo noise it hardly tells them apart.
``score``
    the invariant residual of the best *ellipsoid*: the same normalised design, the quadratic part
    constrained by ``4 J - I^2 = 1`` (I the trace, J the sum of the principal 2 x 2 minors of the
    quadric's matrix; Li and Griffiths 2004), which only ellipsoids satisfy. Solved directly: the
    linear part is eliminated in closed form and the quadratic part is the one positive generalised
    eigenvector of a 6 x 6 pencil. The residual is then taken at unit norm like the others. It is
    about 0.15 for boxes and angular rocks whatever their size, and falls to the noise level for
    ellipsoids. This is the model's shape feature by default (``vpp.shape_feature = "shape_score"``).
    The constraint admits ellipsoids whose shortest axis is at least half the longest; flatter
    rocks score as less ellipsoidal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from workbench.core.errors import FeatureError
from workbench.features.pointcloud import as_points

__all__ = ["MIN_ELLIPSOID_POINTS", "EllipsoidFit", "fit_ellipsoid"]

#: A quadric has 10 coefficients (9 degrees of freedom): fewer points fit exactly.
MIN_ELLIPSOID_POINTS = 10

_SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class EllipsoidFit:
    """``coefficients``: the 10 unit-norm coefficients of the raw fit (a..j, module docstring order);
    ``rms``: its root-mean algebraic residual; ``score``: the invariant residual of the best
    ellipsoid; ``quadric_score``: the invariant residual of the best quadric; ``n_points``: points
    used. The residuals are NaN with fewer than 10 points."""

    coefficients: tuple[float, ...]
    rms: float
    score: float
    quadric_score: float
    n_points: int


def _smallest_singular(design: npt.NDArray[np.float64]) -> tuple[float, npt.NDArray[np.float64]]:
    _, s, vt = np.linalg.svd(design, full_matrices=False)
    return float(s[-1]), vt[-1]


def _ellipsoid_constraint(k: float = 4.0) -> npt.NDArray[np.float64]:
    """Matrix C of ``k J - I^2`` over the quadratic coefficients (a, b, c, sqrt2 d, sqrt2 e, sqrt2 f)."""
    c = np.zeros((6, 6))
    c[:3, :3] = (k - 2) / 2
    c[range(3), range(3)] = -1.0
    c[range(3, 6), range(3, 6)] = -k / 2
    return c


_C = _ellipsoid_constraint()


def _ellipsoid_residual(design: npt.NDArray[np.float64]) -> float:
    """RMS of ``design @ w`` for the unit-norm ``w`` of the best ellipsoid (Li-Griffiths, k = 4)."""
    from scipy.linalg import eigh

    r: npt.NDArray[np.float64] = np.asarray(np.linalg.qr(design, mode="r"))  # r.T r = design.T design
    scatter = r.T @ r
    s11, s12, s22 = scatter[:6, :6], scatter[:6, 6:], scatter[6:, 6:]
    elim = np.linalg.lstsq(s22, s12.T, rcond=None)[0]  # linear part = -elim @ quadratic part
    m = s11 - s12 @ elim
    m = (m + m.T) / 2
    m += np.eye(6) * (1e-12 * max(float(np.trace(m)), 1e-300))
    mu, vecs = eigh(_C, m)  # C v = mu M v; M positive definite, C has one positive eigenvalue
    quad = vecs[:, int(np.argmax(mu))]
    w = np.concatenate([quad, -elim @ quad])
    w /= np.linalg.norm(w)
    return math.sqrt(max(float(w @ scatter @ w), 0.0) / len(design))


def fit_ellipsoid(xyz: npt.ArrayLike) -> EllipsoidFit:
    """Fit a quadric to ``xyz`` (N, 3, metres) by SVD of its design matrix (see the module docstring)."""
    pts = as_points(xyz)
    n = len(pts)
    if n < MIN_ELLIPSOID_POINTS:
        return EllipsoidFit(tuple([math.nan] * 10), math.nan, math.nan, math.nan, n)
    if not np.isfinite(pts).all():
        raise FeatureError("fit_ellipsoid needs finite points")
    x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
    raw = np.stack([x * x, y * y, z * z, 2 * x * y, 2 * x * z, 2 * y * z, 2 * x, 2 * y, 2 * z,
                    np.ones(n)], axis=1)
    s_raw, w = _smallest_singular(raw)
    q = pts - pts.mean(axis=0)
    spread = math.sqrt(float(np.mean(np.einsum("ij,ij->i", q, q))))
    if spread > 0:
        u, v, t = (q / spread).T
        inv = np.stack([u * u, v * v, t * t, _SQRT2 * u * v, _SQRT2 * u * t, _SQRT2 * v * t, u, v, t,
                        np.ones(n)], axis=1)
        s_inv, _ = _smallest_singular(inv)
        quadric_score = s_inv / math.sqrt(n)
        score = _ellipsoid_residual(inv)
    else:
        quadric_score = score = 0.0
    return EllipsoidFit(tuple(float(c) for c in w), s_raw / math.sqrt(n), score, quadric_score, n)
