"""Bayesian linear regression with right-censored targets (a Bayesian Tobit model).

A rock that did not move under the arm's push tells us less than its peak force says: the force it
needs is at least that peak (the arm gave up at its limit), not equal to it. Fitting such runs as
exact targets flattens every size effect at the limit (the study's three heavy rocks all read about
20 N), and a linear model then splits rock size between volume and every other size proxy with
signs that mean nothing. This model instead treats the target of a censored row as a lower bound
of the force it needs:

    f_i = b + x_i . w + e_i,  e_i ~ N(0, s^2);   observed f_i (moved),  f_i >= y_i (held)

with a Gaussian prior w ~ N(0, I / alpha) on the (standardised) features and flat priors on the
intercept and log s. The posterior mode comes from L-BFGS on the exact log posterior; the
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

import numpy as np
import numpy.typing as npt
from sklearn.base import BaseEstimator, RegressorMixin

from workbench.core.errors import AnalysisError

__all__ = ["CensoredBayesianRegression"]

FloatArray = npt.NDArray[np.float64]


def _terms(z: FloatArray, y: FloatArray, cens: npt.NDArray[np.bool_], s: float
           ) -> tuple[float, FloatArray, float, FloatArray]:
    """Negative log likelihood, its gradient in z and in log s, and its curvature in z."""
    from scipy.special import log_ndtr

    r = (y - z) / s
    u = (z - y) / s  # censored rows: P(f >= y) = Phi(u)
    exact = ~cens
    nll = float(np.sum(0.5 * r[exact] ** 2) + exact.sum() * math.log(s))
    lc = log_ndtr(u[cens])
    nll -= float(np.sum(lc))
    mills = np.exp(-0.5 * u[cens] ** 2 - 0.5 * math.log(2 * math.pi) - lc)  # phi(u) / Phi(u)
    gz = np.empty_like(z)
    gz[exact] = -r[exact] / s
    gz[cens] = -mills / s
    g_log_s = float(np.sum(1.0 - r[exact] ** 2) + np.sum(mills * u[cens]))
    hz = np.empty_like(z)
    hz[exact] = 1.0 / s**2
    hz[cens] = mills * (u[cens] + mills) / s**2
    return nll, gz, g_log_s, hz


class CensoredBayesianRegression(RegressorMixin, BaseEstimator):  # type: ignore[misc]
    """scikit-learn style regressor: ``fit(X, y, censored=None)``, ``predict(X, return_std=False)``.

    ``censored`` (n,) bool marks rows whose target is a lower bound. After ``fit``: ``coef_`` (d,)
    and ``intercept_`` (posterior mode), ``sigma_`` (d, d) posterior covariance of ``coef_``,
    ``alpha_`` prior precision, ``noise_std_`` s, ``n_iter_`` evidence iterations,
    ``n_censored_`` censored training rows, ``used_bounds_`` False when fewer than 2 rows had an
    exact target (bounds alone place nothing, so every row was then fitted as exact).
    """

    def __init__(self, max_iter: int = 30, tol: float = 1e-3) -> None:
        self.max_iter = max_iter
        self.tol = tol

    def fit(self, x: npt.ArrayLike, y: npt.ArrayLike,
            censored: npt.ArrayLike | None = None) -> CensoredBayesianRegression:
        from scipy.optimize import minimize

        xa = np.asarray(x, dtype=np.float64)
        ya = np.asarray(y, dtype=np.float64)
        n, d = xa.shape
        cens = np.zeros(n, dtype=bool) if censored is None else np.asarray(censored, dtype=bool)
        if cens.shape != (n,) or ya.shape != (n,):
            raise AnalysisError(f"censored fit needs x (n, d), y (n,) and censored (n,); got {xa.shape}, "
                                f"{ya.shape}, {cens.shape}")
        # bounds alone place nothing (the likelihood grows without limit with the intercept): with
        # fewer than 2 exact rows every row is fitted as exact, as bayesian_ridge would
        self.used_bounds_ = bool((~cens).sum() >= 2)
        if not self.used_bounds_:
            cens = np.zeros(n, dtype=bool)
        a = np.column_stack([np.ones(n), xa])
        # start: least squares on every row as if exact (a small ridge keeps it defined)
        beta = np.linalg.solve(a.T @ a + 1e-6 * np.eye(d + 1), a.T @ ya)
        log_s = math.log(max(float(np.std(ya - a @ beta)), 1e-6))
        alpha = 1.0 / max(float(np.var(ya)), 1e-12)
        prior = np.r_[0.0, np.ones(d)]

        def objective(p: FloatArray, alpha: float) -> tuple[float, FloatArray]:
            b, ls = p[:-1], float(p[-1])
            nll, gz, gls, _ = _terms(a @ b, ya, cens, math.exp(ls))
            val = nll + 0.5 * alpha * float(np.sum(prior * b * b))
            return val, np.r_[a.T @ gz + alpha * prior * b, gls]

        p = np.r_[beta, log_s]
        self.n_iter_ = 0
        for it in range(self.max_iter):
            res = minimize(objective, p, args=(alpha,), jac=True, method="L-BFGS-B",
                           options={"maxiter": 2000, "gtol": 1e-8})
            p = res.x
            b, s = p[:-1], math.exp(float(p[-1]))
            _, _, _, hz = _terms(a @ b, ya, cens, s)
            hess = (a * hz[:, None]).T @ a + alpha * np.diag(prior) + 1e-10 * np.eye(d + 1)
            cov = np.linalg.inv(hess)
            w = b[1:]
            new_alpha = d / max(float(w @ w + np.trace(cov[1:, 1:])), 1e-300)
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
        self._cov = cov
        self.sigma_ = cov[1:, 1:]
        self.n_censored_ = int(cens.sum()) if self.used_bounds_ else 0
        self.n_features_in_ = d
        return self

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
