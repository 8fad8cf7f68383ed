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
fit then says so with a :class:`~workbench.analysis.FitWarning`). The noise s the model reports
and predicts with is the mode corrected for the degrees of freedom the coefficients take (the
evidence's ``n - gamma`` in place of the likelihood's ``n``: see :func:`_dof_corrected_noise`). The
posterior of (b, w) is its Laplace approximation; ``alpha`` is chosen by MacKay's evidence update
(as scikit-learn's ``BayesianRidge`` does), so no penalty is tuned by hand. Predictions are of the
force the push needs (the latent f), with the coefficient uncertainty and the noise in the
predictive standard deviation: the pushable decision P(f <= delta) is then about the rock, not
about where the arm gave up.

Without censored rows the model is ordinary Bayesian linear regression (tested against
``BayesianRidge``).

The unit of the uncertainty is the run when ``fit`` is given ``groups`` (the run of each row): the
frames of one run share its f_max and outcome and see nearly the same rock, so they are not
independent samples, and a posterior that counts them as such reports standard deviations up to
sqrt(frames per run) too small. The posterior mode is still the fit on every frame (the frames of
one approach carry real information: what changes along it, such as where the rock sits in front
of the robot, does not change the force), but its covariance is measured over runs
(:func:`_run_level_covariance`): a leave-one-run-out jackknife of the mode gives its spread when
runs, not frames, are resampled, and each direction of the frame-level posterior is widened to it
(never narrowed). The noise s is then corrected for the degrees of freedom with the number of
independent residuals the runs give (:func:`_design_effect`). A held run's frames enter both as
the bounds they are, so the censored likelihood is unchanged. ``bench/bench_sbc.py`` measures the
coverage of the 95 % intervals against a known law, with and without ``groups``.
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


def _dof_corrected_noise(s: float, hz: FloatArray, gamma: float, design_effect: float) -> float:
    """The noise s of the posterior mode, corrected for the parameters the fit spends on the rows.

    The mode with a flat prior on log s is the maximum likelihood estimate, which divides the
    squared residuals by n where the evidence divides them by ``n - gamma`` (``gamma``: the
    effective number of parameters, the trace of the data's share of the posterior precision;
    MacKay's update, as ``BayesianRidge`` makes it). A censored row counts as the fraction of an
    exact row its curvature ``hz * s^2`` is (between 0 and 1), and ``n`` is divided by the
    residuals' ``design_effect`` (the frames of a run share most of their residual: 40 runs of 20
    frames leave about 40 independent residuals, not 800, and with 5 coefficients the mode is then
    6 % too small). Without censored rows and with a design effect of 1 this is exactly the
    evidence update; the denominator is kept at 1 or more (a fit with no noise left to measure is
    flagged by the noise floor instead)."""
    n_eff = float(np.sum(hz)) * s * s / design_effect
    return s * math.sqrt(n_eff / max(n_eff - gamma, 1.0))


def _runs(groups: npt.ArrayLike, n: int) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
    """The run index (0 .. runs - 1) of each of the ``n`` rows and the number of rows of each run."""
    g = np.asarray(groups)
    if g.shape != (n,):
        raise AnalysisError(f"censored fit needs groups (n,) = ({n},), one run code per row; got {g.shape}")
    _, run, counts = np.unique(g, return_inverse=True, return_counts=True)
    return np.asarray(run.reshape(-1), dtype=np.intp), np.asarray(counts, dtype=np.intp)


def _design_effect(resid: FloatArray, run: npt.NDArray[np.intp], counts: npt.NDArray[np.intp]) -> float:
    """Kish's design effect of residuals ``resid`` (n,) grouped by ``run``: ``1 + (m - 1) rho``,
    with ``m`` the frames per run (weighted by frames: sum(m_g^2) / n) and ``rho`` the share of the
    residuals' variance that lies between runs (one-way analysis of variance, in [0, 1]). 1 when
    every run has one frame; ``m`` when a run's frames share their residual."""
    n, g = resid.size, counts.size
    m = float(np.sum(counts.astype(np.float64) ** 2)) / n
    if g < 2 or n <= g:
        return m if g < 2 else 1.0
    means = np.bincount(run, resid, minlength=g) / counts
    within = float(np.sum((resid - means[run]) ** 2)) / (n - g)
    between_ms = float(np.sum(counts * (means - resid.mean()) ** 2)) / (g - 1)
    n0 = (n - m) / (g - 1)
    between = max((between_ms - within) / n0, 0.0)
    rho = between / (between + within) if between + within > 0.0 else 1.0
    return 1.0 + (m - 1.0) * rho


_INFLATION_CAP: Final = 4.0
"""The run-level covariance widens a direction of the frame-level posterior by at most this many
times the inflation of frames that are exact copies of each other (the frames per run): a
jackknife over a few runs swings without bound when one run alone carries a direction."""


def _run_level_covariance(cov: FloatArray, hess: FloatArray, a: FloatArray, gz: FloatArray, hz: FloatArray,
                          run: npt.NDArray[np.intp], counts: npt.NDArray[np.intp]) -> FloatArray:
    """The posterior covariance ``cov`` (p, p) of the mode (``hess`` its precision; ``a`` (n, p)
    the design, ``gz`` and ``hz`` (n,) the likelihood's gradient and curvature by row) widened to
    the spread of the mode over runs.

    The spread is a leave-one-run-out jackknife: without run ``g`` the mode moves by one Newton
    step, ``(hess - H_g)^-1 g_g`` (``g_g``, ``H_g``: the run's gradient and curvature, its held
    frames' bounds included), and ``R = (G - 1) / G * sum_g (d_g - mean d)(d_g - mean d)^T`` is
    the jackknife's covariance. In the frame-level posterior's own coordinates
    (``M = cov^-1/2 R cov^-1/2``) each eigenvalue is the factor by which the runs widen that
    direction: it is kept at 1 or more (frames of a run are never worth more than independent
    frames) and below :data:`_INFLATION_CAP` times the frames per run. G runs measure at most
    G - 1 directions: when that is fewer than the p coefficients, the directions left over get
    at least the frames per run (a run's frames as exact copies: one sample per run). Without
    censored rows and with features constant within runs, this is the usual cluster-robust
    (jackknife, CR3) covariance of linear regression."""
    p = cov.shape[0]
    g = counts.size
    m = float(np.sum(counts.astype(np.float64) ** 2)) / run.size
    order = np.argsort(run, kind="stable")
    edges = np.r_[0, np.cumsum(counts)]
    step = np.empty((g, p))
    for k in range(g):
        rows = order[edges[k]:edges[k + 1]]
        ak = a[rows]
        grad = ak.T @ gz[rows]
        step[k] = np.linalg.lstsq(hess - (ak * hz[rows, None]).T @ ak, grad, rcond=None)[0]
    dev = step - step.mean(axis=0)
    spread = dev.T @ dev * (g - 1) / g
    w, v = np.linalg.eigh(cov)
    w = np.clip(w, 0.0, None)
    half = (v * np.sqrt(w)) @ v.T
    inv_half = (v * np.where(w > 0, 1.0 / np.sqrt(np.where(w > 0, w, 1.0)), 0.0)) @ v.T
    lam, u = np.linalg.eigh(inv_half @ spread @ inv_half)
    lam = np.clip(lam, 1.0, _INFLATION_CAP * m)
    unresolved = p - min(g - 1, p)
    lam[:unresolved] = np.maximum(lam[:unresolved], m)  # the smallest: what the runs leave unmeasured
    out = half @ (u * lam) @ u.T @ half
    return np.asarray((out + out.T) / 2, dtype=np.float64)


class CensoredBayesianRegression(RegressorMixin, BaseEstimator):  # type: ignore[misc]
    """scikit-learn style regressor: ``fit(X, y, censored=None, groups=None)``,
    ``predict(X, return_std=False)``.

    ``censored`` (n,) bool marks rows whose target is a lower bound; ``groups`` (n,) the run of each
    row (given, the posterior's uncertainty counts runs, not frames: see the module docstring).
    After ``fit``: ``coef_`` (d,) and ``intercept_`` (posterior mode), ``sigma_`` (d, d) posterior
    covariance of ``coef_`` (measured over runs with ``groups``), ``n_runs_`` the runs (the rows
    without ``groups``), ``design_effect_`` the residuals' design effect (1 without ``groups``),
    ``alpha_`` prior precision, ``noise_std_`` s (the mode corrected for the degrees of freedom the
    fit uses), ``n_iter_`` evidence iterations,
    ``n_censored_`` censored training rows, ``used_bounds_`` False when fewer than 2 rows had an
    exact target (bounds alone place nothing, so every row was then fitted as exact),
    ``noise_at_floor_`` True when s ended at its floor, ``min_noise_ratio`` times the targets'
    standard deviation (the exact targets were fitted exactly: too few rows for the features).
    """

    def __init__(self, max_iter: int = 30, tol: float = 1e-3, min_noise_ratio: float = 1e-3) -> None:
        self.max_iter = max_iter
        self.tol = tol
        self.min_noise_ratio = min_noise_ratio

    def fit(self, x: npt.ArrayLike, y: npt.ArrayLike, censored: npt.ArrayLike | None = None,
            groups: npt.ArrayLike | None = None) -> CensoredBayesianRegression:
        """Fit on ``x`` (n, d), ``y`` (n,), ``censored`` (n,) and ``groups`` (n,) (the run of each
        row; None: every row is independent); a :class:`FitWarning` when the fit reproduces the
        exact targets to within the noise floor (too few rows for the features)."""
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
        run, counts = _runs(groups, n) if groups is not None else (None, None)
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
        # the uncertainty of the mode: the noise corrected for the degrees of freedom, then (with
        # groups) the covariance measured over runs
        z = a @ b
        _, gz, _, hz = _terms(z, ya, cens, s)
        data_prec = (a * hz[:, None]).T @ a
        gamma = float(np.trace(cov @ data_prec))
        self.design_effect_ = 1.0 if run is None or counts is None else _design_effect(-gz * s * s, run,
                                                                                          counts)
        s = _dof_corrected_noise(s, hz, gamma, self.design_effect_)
        _, gz, _, hz = _terms(z, ya, cens, s)
        hess = (a * hz[:, None]).T @ a + alpha * np.diag(prior) + 1e-10 * np.eye(d + 1)
        cov = np.linalg.inv(hess)
        if run is not None and counts is not None:
            cov = _run_level_covariance(cov, hess, a, gz, hz, run, counts)
        self.n_runs_ = n if counts is None else int(counts.size)
        self.alpha_ = alpha
        self.intercept_ = float(p[0])
        self.coef_ = np.asarray(p[1:-1], dtype=np.float64)
        self.noise_std_ = s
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
