"""Regressors by name, each a scikit-learn Pipeline (StandardScaler, then the model) with a
predictive normal distribution.

``censored_bayes`` (the default) is the study's Bayesian linear model with the runs where the rock
held treated as lower bounds of the force it needs (:mod:`workbench.analysis.censored`), fitted on
every frame with its uncertainty measured over runs (a leave-one-run-out jackknife), so its
coefficient and predictive standard deviations count runs, not the near-identical frames of each
run (fitted without the runs, as :func:`fit_estimator` does when it is given no ``groups``, the same
fit counts every frame as an independent sample: the same coefficients and predictions, standard
deviations up to sqrt(frames per run) too small; that is how it reported before);
``bayesian_ridge`` is the study's model as published (every peak an exact target, every frame a
sample);
``gaussian_process`` (an RBF kernel plus white noise on the standardised features) is the non-linear
comparison. All predict a mean and a standard deviation that includes the noise, so the predictive
intervals can be checked against held-out runs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from workbench.analysis.config import ESTIMATOR_NAMES, FitConfig
from workbench.core.errors import AnalysisError

__all__ = ["ESTIMATORS", "VIF_COLLINEAR", "Coefficient", "EstimatorSpec", "coefficients", "fit_estimator",
           "make_estimator", "predict_normal", "variance_inflation"]

FloatArray = npt.NDArray[np.float64]
_BATCH: Final = 65_536


@dataclass(frozen=True)
class EstimatorSpec:
    """A regressor the fit can use: ``build(config)`` returns an unfitted Pipeline; ``linear`` says
    whether it has coefficients; ``max_rows(config)`` caps the training rows (None: all);
    ``censored``: its model takes ``censored=`` in ``fit`` (lower-bound targets); ``grouped``: its
    model takes ``groups=`` (the run of each row) in ``fit`` and measures its uncertainty over runs;
    ``revision`` counts changes to what the estimator computes from the same rows and config (a
    model's identity should include it: ``censored_bayes`` 2 measures its uncertainty over runs,
    where 1 counted every frame as independent)."""

    name: str
    description: str
    build: Callable[[FitConfig], Any]
    linear: bool
    max_rows: Callable[[FitConfig], int | None]
    censored: bool = False
    grouped: bool = False
    revision: int = 1


def _bayesian_ridge(config: FitConfig) -> Any:
    from sklearn.linear_model import BayesianRidge
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import StandardScaler

    del config
    return Pipeline([("scaler", StandardScaler()), ("model", BayesianRidge())])


def _censored_bayes(config: FitConfig) -> Any:
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import StandardScaler

    from workbench.analysis.censored import CensoredBayesianRegression

    del config
    return Pipeline([("scaler", StandardScaler()), ("model", CensoredBayesianRegression())])


def _gaussian_process(config: FitConfig) -> Any:
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import StandardScaler

    kernel = (ConstantKernel(1.0) * RBF(length_scale=1.0)
              + WhiteKernel(noise_level=0.1, noise_level_bounds=(1e-10, 1e3)))
    gp = GaussianProcessRegressor(kernel=kernel, normalize_y=True, n_restarts_optimizer=0,
                                  random_state=config.seed)
    return Pipeline([("scaler", StandardScaler()), ("model", gp)])


ESTIMATORS: Final[Mapping[str, EstimatorSpec]] = {
    "censored_bayes": EstimatorSpec(
        "censored_bayes", "StandardScaler + Bayesian linear regression, held rocks as lower bounds (Tobit), "
        "its uncertainty measured over runs", _censored_bayes, True, lambda _cfg: None, censored=True,
        grouped=True, revision=2),
    "bayesian_ridge": EstimatorSpec("bayesian_ridge", "StandardScaler + BayesianRidge (the study's model)",
                                    _bayesian_ridge, True, lambda _cfg: None),
    "gaussian_process": EstimatorSpec(
        "gaussian_process", "StandardScaler + GaussianProcessRegressor (constant * RBF + white noise)",
        _gaussian_process, False, lambda cfg: cfg.max_gp_samples),
}
"""Every estimator by name (the names :data:`~workbench.analysis.config.ESTIMATOR_NAMES` declares)."""

if tuple(ESTIMATORS) != ESTIMATOR_NAMES:  # pragma: no cover - a programming error, caught at import
    raise AssertionError(f"ESTIMATORS {tuple(ESTIMATORS)} differ from ESTIMATOR_NAMES {ESTIMATOR_NAMES}")


def _spec(name: str) -> EstimatorSpec:
    try:
        return ESTIMATORS[name]
    except KeyError:
        raise AnalysisError(f"unknown estimator {name!r} (estimators: {', '.join(ESTIMATORS)})") from None


def make_estimator(config: FitConfig) -> Any:
    """An unfitted Pipeline for ``config.estimator``."""
    return _spec(config.estimator).build(config)


def fit_estimator(config: FitConfig, x: FloatArray, y: FloatArray,
                  censored: npt.NDArray[np.bool_] | None = None,
                  groups: npt.NDArray[np.int64] | None = None) -> Any:
    """Fit a new Pipeline on features ``x`` (n, d) and target ``y`` (n,); estimators with a row cap
    train on a random subset (seeded by ``config.seed``). ``censored`` (n,) marks lower-bound
    targets; estimators that cannot use it treat every target as exact. ``groups`` (n,) is the run
    of each row: a ``grouped`` estimator measures its uncertainty over runs (None: every row is
    independent)."""
    if x.shape[0] < 2:
        raise AnalysisError(f"need at least 2 training rows to fit; got {x.shape[0]}")
    spec = _spec(config.estimator)
    cap = spec.max_rows(config)
    if cap is not None and x.shape[0] > cap:
        rows = np.sort(np.random.default_rng(config.seed).choice(x.shape[0], size=cap, replace=False))
        x, y = x[rows], y[rows]
        censored = None if censored is None else censored[rows]
        groups = None if groups is None else groups[rows]
    pipeline = spec.build(config)
    params: dict[str, Any] = {}
    if spec.censored:
        params["model__censored"] = censored
    if spec.grouped and groups is not None:
        params["model__groups"] = groups
    pipeline.fit(x, y, **params)
    return pipeline


def predict_normal(pipeline: Any, x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Predictive mean and standard deviation (N) for each row of ``x`` (in batches)."""
    n = x.shape[0]
    mean = np.empty(n, dtype=np.float64)
    std = np.empty(n, dtype=np.float64)
    for lo in range(0, n, _BATCH):
        mu, sd = pipeline.predict(x[lo:lo + _BATCH], return_std=True)
        mean[lo:lo + _BATCH] = mu
        std[lo:lo + _BATCH] = sd
    return mean, std


@dataclass(frozen=True)
class Coefficient:
    """One feature's weight and posterior standard deviation: ``coef``/``std`` per standard
    deviation of the feature (N per sd, "standardised"), ``coef_original``/``std_original`` per unit
    of the feature (N per m, per rad, ...).

    ``censored_bayes`` measures ``std`` over runs (fitted with the run of each row: see
    :mod:`~workbench.analysis.censored`). ``bayesian_ridge`` (and ``censored_bayes`` fitted without
    the runs) counts frames as independent rows; a run's frames share its label, so with F
    near-identical frames per run its honest spread is up to sqrt(F) times larger than its ``std``.

    ``vif``: the feature's variance inflation factor over the training rows, 1 / (1 - R^2) of the
    feature regressed on the others (:func:`variance_inflation`). Above :data:`VIF_COLLINEAR` the
    feature is nearly a combination of others (volume and the box dimensions; theta and the normal):
    the fit and its predictions stand, but how the effect is shared between those features, and so
    the sign of each one's coefficient, is not determined by the data.
    """

    coef: float
    std: float
    coef_original: float
    std_original: float
    vif: float = math.nan

    def as_dict(self) -> dict[str, float]:
        return {"coef": self.coef, "std": self.std, "coef_original": self.coef_original,
                "std_original": self.std_original, "vif": self.vif}


VIF_COLLINEAR: Final = 10.0
"""Variance inflation factor above which a coefficient is flagged as not interpretable alone."""


def variance_inflation(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Variance inflation factor of each column of ``x`` (n, p): the diagonal of the inverse of the
    columns' correlation matrix; inf for a column that is an exact combination of others (or
    constant), 1 when p = 1."""
    x = np.asarray(x, dtype=np.float64)
    p = x.shape[1]
    if p == 1:
        return np.ones(1)
    sd = x.std(axis=0)
    out = np.full(p, np.inf)
    ok = sd > 0
    if ok.sum() >= 2:
        corr = np.corrcoef(x[:, ok], rowvar=False)
        try:
            inv = np.linalg.inv(corr)
            vals = np.diag(inv)
            out[ok] = np.where(np.isfinite(vals) & (vals > 0), vals, np.inf)
        except np.linalg.LinAlgError:
            pass
    elif ok.sum() == 1:
        out[ok] = 1.0
    return out


def coefficients(pipeline: Any, features: Sequence[str]) -> tuple[dict[str, Coefficient], float | None]:
    """Coefficients by feature and the intercept in original units (N), for a fitted linear Pipeline
    (``({}, None)`` for a non-linear one)."""
    model = pipeline.named_steps["model"]
    if not hasattr(model, "coef_") or not hasattr(model, "sigma_"):
        return {}, None
    scaler = pipeline.named_steps["scaler"]
    coef = np.asarray(model.coef_, dtype=np.float64)
    sd = np.sqrt(np.clip(np.diag(np.asarray(model.sigma_, dtype=np.float64)), 0.0, None))
    scale = np.asarray(scaler.scale_, dtype=np.float64)
    mean = np.asarray(scaler.mean_, dtype=np.float64)
    out = {name: Coefficient(float(coef[j]), float(sd[j]), float(coef[j] / scale[j]), float(sd[j] / scale[j]))
           for j, name in enumerate(features)}
    intercept = float(model.intercept_) - float(np.sum(coef * mean / scale))
    return out, intercept
