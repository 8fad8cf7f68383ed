"""Bayesian linear regression with right-censored targets (a Bayesian Tobit model).

A rock that did not move under the arm's push tells us less than its peak force says: the force it
needs is at least that peak (the arm gave up at its limit), not equal to it. Fitting such runs as
exact targets flattens every size effect at the limit (the study's three heavy rocks all read about
20 N), and a linear model then splits rock size between volume and every other size proxy with
signs that mean nothing. This model instead treats the target of a censored row as a lower bound
of the force it needs:

    f_i = b + x_i . w + e_i,  e_i ~ N(0, s^2);   observed f_i (moved),  f_i >= y_i (held)

with a Gaussian prior w ~ N(0, I / alpha) on the (standardised) features and flat priors on the
intercept and log s. The posterior mode comes from L-BFGS-B on the exact log posterior, computed in
log space (``log_ndtr``, the Mills ratio through ``erfcx``) inside a box scaled by the targets, so
the objective and its gradient are finite wherever the optimiser looks; s is kept above
``min_noise_ratio`` of the targets' standard deviation, because with too few rows for the features
the exact targets can be fitted exactly and the likelihood would grow without limit as s -> 0 (the
fit then says so with a :class:`~workbench.analysis.FitWarning`). The
posterior of (b, w) is its Laplace approximation; ``alpha`` is chosen by MacKay's evidence update
(as scikit-learn's ``BayesianRidge`` does), so no penalty is tuned by hand. Predictions are of the
force the push needs (the latent f), with the coefficient uncertainty and the noise in the
predictive standard deviation: the pushable decision P(f <= delta) is then about the rock, not
about where the arm gave up.

Without censored rows the model is ordinary Bayesian linear regression (tested against
``BayesianRidge``).
"""

from __future__ import annotations

import math
import warnings
from typing import Final

import numpy as np
import numpy.typing as npt
from sklearn.base import BaseEstimator, RegressorMixin

from workbench.analysis.diagnostics import FitWarning
from workbench.core.errors import AnalysisError

__all__ = ["CensoredBayesianRegression"]

FloatArray = npt.NDArray[np.float64]
_SQRT_2_OVER_PI: Final = math.sqrt(2.0 / math.pi)
_COEF_BOUND: Final = 1e6
"""The optimiser keeps each coefficient within this many target scales (N per sd of a standardised
feature): far beyond any fit, but it keeps every value the objective sees finite."""
_ALPHA_RANGE: Final = (1e-12, 1e12)
"""The evidence update keeps the prior precision within this range times 1 / (target scale)^2."""


def _terms(z: FloatArray, y: FloatArray, cens: npt.NDArray[np.bool_], s: float
           ) -> tuple[float, FloatArray, float, FloatArray]:
    """Negative log likelihood, its gradient in z and in log s, and its curvature in z.

    Every term is in log space or a bounded ratio, so they are finite for any finite ``z`` and
    ``s > 0`` the optimiser visits: ``log Phi(u)`` is ``log_ndtr`` and the inverse Mills ratio
    ``phi(u) / Phi(u)`` is ``sqrt(2 / pi) / erfcx(-u / sqrt(2))`` (no exp of a difference of
    huge numbers: about ``-u`` far below the bound, 0 far above it)."""
    from scipy.special import erfcx, log_ndtr

    r = (y - z) / s
    u = (z - y) / s  # censored rows: P(f >= y) = Phi(u)
    exact = ~cens
    nll = float(np.sum(0.5 * r[exact] ** 2) + exact.sum() * math.log(s))
    uc = u[cens]
    nll -= float(np.sum(log_ndtr(uc)))
    mills = _SQRT_2_OVER_PI / erfcx(-uc / math.sqrt(2.0))  # phi(u) / Phi(u); erfcx -> inf gives 0
    gz = np.empty_like(z)
    gz[exact] = -r[exact] / s
    gz[cens] = -mills / s
    g_log_s = float(np.sum(1.0 - r[exact] ** 2) + np.sum(mills * uc))
    hz = np.empty_like(z)
    hz[exact] = 1.0 / s**2
    # the curvature of -log Phi(u) is in (0, 1); the clip keeps the rounding of u + mills there
    hz[cens] = np.clip(mills * (uc + mills), 0.0, 1.0) / s**2
    return nll, gz, g_log_s, hz


class CensoredBayesianRegression(RegressorMixin, BaseEstimator):  # type: ignore[misc]
    """scikit-learn style regressor: ``fit(X, y, censored=None)``, ``predict(X, return_std=False)``.

    ``censored`` (n,) bool marks rows whose target is a lower bound. After ``fit``: ``coef_`` (d,)
    and ``intercept_`` (posterior mode), ``sigma_`` (d, d) posterior covariance of ``coef_``,
    ``alpha_`` prior precision, ``noise_std_`` s, ``n_iter_`` evidence iterations,
    ``n_censored_`` censored training rows, ``used_bounds_`` False when fewer than 2 rows had an
    exact target (bounds alone place nothing, so every row was then fitted as exact),
    ``noise_at_floor_`` True when s ended at its floor, ``min_noise_ratio`` times the targets'
    standard deviation (the exact targets were fitted exactly: too few rows for the features).
    """

    def __init__(self, max_iter: int = 30, tol: float = 1e-3, min_noise_ratio: float = 1e-3) -> None:
        self.max_iter = max_iter
        self.tol = tol
        self.min_noise_ratio = min_noise_ratio

    def fit(self, x: npt.ArrayLike, y: npt.ArrayLike,
            censored: npt.ArrayLike | None = None) -> CensoredBayesianRegression:
        """Fit on ``x`` (n, d), ``y`` (n,) and ``censored`` (n,); a :class:`FitWarning` when the fit
        reproduces the exact targets to within the noise floor (too few rows for the features)."""
        from scipy.optimize import minimize

        xa = np.asarray(x, dtype=np.float64)
        ya = np.asarray(y, dtype=np.float64)
        n, d = xa.shape
        cens = np.zeros(n, dtype=bool) if censored is None else np.asarray(censored, dtype=bool)
        if cens.shape != (n,) or ya.shape != (n,):
            raise AnalysisError(f"censored fit needs x (n, d), y (n,) and censored (n,); got {xa.shape}, "
                                f"{ya.shape}, {cens.shape}")
        if not (np.isfinite(xa).all() and np.isfinite(ya).all()):
            raise AnalysisError("censored fit needs finite x and y; leave rows with NaN features out")
        if not 0.0 < self.min_noise_ratio < 1.0:
            raise AnalysisError(f"'min_noise_ratio' must be a float in (0, 1); got {self.min_noise_ratio!r}")
        # bounds alone place nothing (the likelihood grows without limit with the intercept): with
        # fewer than 2 exact rows every row is fitted as exact, as bayesian_ridge would
        self.used_bounds_ = bool((~cens).sum() >= 2)
        if not self.used_bounds_:
            cens = np.zeros(n, dtype=bool)
        a = np.column_stack([np.ones(n), xa])
        # the target's scale sets the box the optimiser searches: the noise s at least
        # min_noise_ratio of it (with a flat prior on log s, exact rows fitted exactly would drive s,
        # and the likelihood, without limit), every coefficient and s within _COEF_BOUND of it
        top = max(float(np.max(np.abs(ya))), 1.0)
        scale = max(float(np.std(ya)), 1e-6 * top)
        span = _COEF_BOUND * (scale + top)
        log_s_min = math.log(self.min_noise_ratio * scale)
        bounds = [(-span, span)] * (d + 1) + [(log_s_min, math.log(span))]
        # start: least squares on every row as if exact (a small ridge keeps it defined)
        beta = np.clip(np.linalg.solve(a.T @ a + 1e-6 * np.eye(d + 1), a.T @ ya), -span, span)
        log_s = min(max(math.log(max(float(np.std(ya - a @ beta)), 1e-6)), log_s_min), math.log(span))
        alpha_lo, alpha_hi = (r / scale**2 for r in _ALPHA_RANGE)
        alpha = min(max(1.0 / max(float(np.var(ya)), 1e-12), alpha_lo), alpha_hi)
        prior = np.r_[0.0, np.ones(d)]

        def objective(p: FloatArray, alpha: float) -> tuple[float, FloatArray]:
            b, ls = p[:-1], float(p[-1])
            nll, gz, gls, _ = _terms(a @ b, ya, cens, math.exp(ls))
            val = nll + 0.5 * alpha * float(np.sum(prior * b * b))
            return val, np.r_[a.T @ gz + alpha * prior * b, gls]

        p = np.r_[beta, log_s]
        self.n_iter_ = 0
        for it in range(self.max_iter):
            res = minimize(objective, p, args=(alpha,), jac=True, method="L-BFGS-B", bounds=bounds,
                           options={"maxiter": 2000, "gtol": 1e-8})
            p = res.x
            b, s = p[:-1], math.exp(float(p[-1]))
            _, _, _, hz = _terms(a @ b, ya, cens, s)
            hess = (a * hz[:, None]).T @ a + alpha * np.diag(prior) + 1e-10 * np.eye(d + 1)
            cov = np.linalg.inv(hess)
            w = b[1:]
            new_alpha = min(max(d / max(float(w @ w + np.trace(cov[1:, 1:])), 1e-300), alpha_lo), alpha_hi)
            self.n_iter_ = it + 1
            done = abs(new_alpha - alpha) <= self.tol * alpha
            alpha = new_alpha
            if done:
                break
        if not np.all(np.isfinite(p)):
            raise AnalysisError("the censored fit did not converge (non-finite coefficients)")
        self.alpha_ = alpha
        self.intercept_ = float(p[0])
        self.coef_ = np.asarray(p[1:-1], dtype=np.float64)
        self.noise_std_ = math.exp(float(p[-1]))
        self.noise_at_floor_ = bool(float(p[-1]) <= log_s_min + 1e-6)
        self._cov = cov
        self.sigma_ = cov[1:, 1:]
        self.n_censored_ = int(cens.sum()) if self.used_bounds_ else 0
        self.n_features_in_ = d
        if self.noise_at_floor_:
            warnings.warn(FitWarning(
                "censored_bayes fitted the exact targets to within its noise floor "
                f"({self.min_noise_ratio:g} of their sd): no noise is left to measure (too few distinct rows "
                "for the features, or noiseless targets), so its predictive intervals are too narrow"),
                stacklevel=2)
        return self

    def __setstate__(self, state: dict[str, object]) -> None:
        state.setdefault("min_noise_ratio", 1e-3)  # model files pickled before it existed
        super().__setstate__(state)

    def predict(self, x: npt.ArrayLike, return_std: bool = False
                ) -> FloatArray | tuple[FloatArray, FloatArray]:
        """Mean of the force the push needs (N); with ``return_std`` also its predictive standard
        deviation (coefficient uncertainty and noise)."""
        xa = np.asarray(x, dtype=np.float64)
        mean = self.intercept_ + xa @ self.coef_
        if not return_std:
            return mean
        a = np.column_stack([np.ones(len(xa)), xa])
        var = np.einsum("ij,jk,ik->i", a, self._cov, a) + self.noise_std_**2
        return mean, np.sqrt(var)
