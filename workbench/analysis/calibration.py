"""Simulation-based calibration of the linear estimators' uncertainty.

A campaign whose law is known is drawn again and again; each estimator is fitted on it and its
95 % intervals are checked against the truth. An honest model's intervals cover the truth 95 % of
the time: the coefficient intervals the true coefficients, the predictive intervals of held-out
runs the force each of them needs.

The generator is built like the workbench's data (:class:`CalibrationSetup`): each run is one rock
with true features ``z`` (n_features) and the force it needs

    F = intercept + (z - m) . w + u,   u ~ N(0, run_effect_n^2)   (the run effect: what the
                                                                    features miss)

seen in ``frames_per_run`` frames whose features carry a little perception noise
(``feature_jitter`` of each feature's spread) and whose target is ``F`` plus a little frame noise
(``frame_noise_n``). A rock needing more than ``limit_n`` holds: every frame of its run is then
observed as "held at >= limit_n" (a censored row with the limit as its bound). The true
coefficients are drawn anew for each replication (normal, ``coef_sd_n`` N per standard deviation of
a feature), so the coverage is averaged over laws, not tuned to one.

``bench/bench_sbc.py`` runs 200 and more replications and prints the table;
``tests/analysis/test_run_level.py`` runs a quick version. Measured (200 replications, 40 runs of
20 frames, 4 features, a fifth of the rocks held): the run-level intervals of ``censored_bayes``
cover the true coefficients 93.5-96 % of the time and the held-out forces 94.8 %, the same fit with
every frame independent 27-34 % and 90.4 %.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Final

import numpy as np
import numpy.typing as npt

from workbench.analysis.config import FitConfig
from workbench.analysis.estimators import coefficients, fit_estimator, predict_normal
from workbench.analysis.metrics import Z95
from workbench.core.errors import AnalysisError

__all__ = ["CALIBRATION_VARIANTS", "CalibrationCampaign", "CalibrationSetup", "CoverageSummary",
           "calibration_campaign", "coverage_study"]

FloatArray = npt.NDArray[np.float64]

CALIBRATION_VARIANTS: Final[Mapping[str, tuple[str, bool]]] = {
    "frames": ("censored_bayes", False),
    "runs": ("censored_bayes", True),
    "bayesian_ridge": ("bayesian_ridge", False),
}
"""The fits a coverage study can compare, by name: (estimator, given the runs). ``runs`` is the
default model as ``workbench fit`` fits it (its uncertainty measured over runs); ``frames`` the same
fit with every frame counted as an independent sample (how it reported before issue 16);
``bayesian_ridge`` the study's model (every frame a sample, every peak an exact target)."""


@dataclass(frozen=True)
class CalibrationSetup:
    """The simulated campaigns (see the module docstring): ``n_runs`` training and ``n_test_runs``
    held-out runs of ``frames_per_run`` frames, ``n_features`` features whose spreads run from 0.01
    to 10 (so coefficients in original units span several orders, as volume and position do),
    forces in N."""

    n_runs: int = 40
    n_test_runs: int = 20
    frames_per_run: int = 20
    n_features: int = 4
    intercept_n: float = 15.0
    coef_sd_n: float = 3.0
    run_effect_n: float = 2.0
    frame_noise_n: float = 0.2
    feature_jitter: float = 0.05
    limit_n: float = 20.0

    def __post_init__(self) -> None:
        if self.n_runs < 2 or self.n_test_runs < 1 or self.frames_per_run < 1 or self.n_features < 1:
            raise AnalysisError(f"a calibration campaign needs at least 2 runs, 1 held-out run, 1 frame and "
                                f"1 feature; got {self.n_runs}, {self.n_test_runs}, {self.frames_per_run}, "
                                f"{self.n_features}")

    @property
    def feature_scales(self) -> FloatArray:
        """Each feature's spread (its standard deviation over runs)."""
        return np.asarray(np.logspace(-2, 1, self.n_features) if self.n_features > 1 else np.ones(1))

    @property
    def feature_names(self) -> tuple[str, ...]:
        return tuple(f"x{j + 1}" for j in range(self.n_features))


@dataclass(frozen=True)
class CalibrationCampaign:
    """Rows of a simulated campaign, one per frame: ``x`` (n, d), ``y`` (n,) the target (the bound
    for a held run), ``censored`` (n,), ``groups`` (n,) run codes and ``force_n`` (n,) the force the
    run's rock needs (its latent ``F``)."""

    x: FloatArray
    y: FloatArray
    censored: npt.NDArray[np.bool_]
    groups: npt.NDArray[np.int64]
    force_n: FloatArray


def calibration_campaign(setup: CalibrationSetup, coef: FloatArray, n_runs: int,
                         rng: np.random.Generator) -> CalibrationCampaign:
    """``n_runs`` runs of the law ``setup.intercept_n + (z - m) . coef`` (``coef`` (d,) per unit of
    each feature; the features ``z`` have mean ``m``, three times their spread) with the setup's run
    effect, frame noise and force limit."""
    d, f = setup.n_features, setup.frames_per_run
    scales = setup.feature_scales
    centre = 3.0 * scales  # positive features, as sizes and distances are
    z = centre + scales * rng.normal(size=(n_runs, d))
    force = setup.intercept_n + (z - centre) @ coef + rng.normal(scale=setup.run_effect_n, size=n_runs)
    x = z[:, None, :] + setup.feature_jitter * scales * rng.normal(size=(n_runs, f, d))
    held = force > setup.limit_n
    y = force[:, None] + rng.normal(scale=setup.frame_noise_n, size=(n_runs, f))
    y[held] = setup.limit_n
    return CalibrationCampaign(x.reshape(-1, d), y.reshape(-1), np.repeat(held, f),
                               np.repeat(np.arange(n_runs, dtype=np.int64), f), np.repeat(force, f))


@dataclass
class _Tally:
    covered: list[npt.NDArray[np.bool_]] = field(default_factory=list)
    error: list[FloatArray] = field(default_factory=list)
    std: list[FloatArray] = field(default_factory=list)
    pi_force: list[float] = field(default_factory=list)
    pi_moved: list[tuple[int, int]] = field(default_factory=list)
    n_warnings: int = 0
    seconds: float = 0.0


@dataclass(frozen=True)
class CoverageSummary:
    """One fit (a name of :data:`CALIBRATION_VARIANTS`) over ``n_rep`` replications. Per
    coefficient (d,): ``coef_coverage``, the share
    of 95 % intervals holding the true coefficient, ``reported_std`` the mean posterior standard
    deviation and ``actual_std`` the spread of the estimate's error (both per standard deviation of
    the feature; an honest model has them equal). ``coef_coverage_all``: every coefficient
    interval pooled. ``pi_force``: share of held-out frames whose 95 % predictive interval holds the
    force their rock needs; ``pi_moved``: the same for the moved held-out runs against their observed
    target. ``held_share``: share of runs held. ``n_warnings``: warnings raised while fitting;
    ``seconds``: time spent fitting and predicting."""

    variant: str
    n_rep: int
    coef_coverage: FloatArray
    reported_std: FloatArray
    actual_std: FloatArray
    coef_coverage_all: float
    pi_force: float
    pi_moved: float
    held_share: float
    n_warnings: int
    seconds: float


def coverage_study(setup: CalibrationSetup, variants: Sequence[str], n_rep: int, seed: int = 0
                   ) -> dict[str, CoverageSummary]:
    """Fit every one of ``variants`` (names of :data:`CALIBRATION_VARIANTS`) on the same ``n_rep``
    simulated campaigns (replication ``i`` drawn with seed ``(seed, i)``) and measure the coverage
    of its 95 % intervals."""
    unknown = [v for v in variants if v not in CALIBRATION_VARIANTS]
    if unknown:
        raise AnalysisError(f"unknown calibration variant {unknown[0]!r} (variants: "
                            f"{', '.join(CALIBRATION_VARIANTS)})")
    tallies = {name: _Tally() for name in variants}
    held = []
    d = setup.n_features
    scales = setup.feature_scales
    for i in range(n_rep):
        rng = np.random.default_rng([seed, i])
        coef = rng.normal(scale=setup.coef_sd_n, size=d) / scales
        train = calibration_campaign(setup, coef, setup.n_runs, rng)
        test = calibration_campaign(setup, coef, setup.n_test_runs, rng)
        held.append(float(train.censored.mean()))
        for name in variants:
            tally = tallies[name]
            estimator, by_run = CALIBRATION_VARIANTS[name]
            start = time.perf_counter()
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                pipe = fit_estimator(FitConfig(estimator=estimator), train.x, train.y, train.censored,
                                     train.groups if by_run else None)
                mean, std = predict_normal(pipe, test.x)
            tally.seconds += time.perf_counter() - start
            tally.n_warnings += len(caught)
            coefs, _ = coefficients(pipe, setup.feature_names)
            est = np.array([c.coef_original for c in coefs.values()])
            sd = np.array([c.std_original for c in coefs.values()])
            tally.covered.append(np.abs(est - coef) <= Z95 * sd)
            tally.error.append((est - coef) * scales)
            tally.std.append(sd * scales)
            tally.pi_force.append(float(np.mean(np.abs(test.force_n - mean) <= Z95 * std)))
            moved = ~test.censored
            tally.pi_moved.append((int(np.sum(np.abs(test.y - mean)[moved] <= Z95 * std[moved])),
                                   int(moved.sum())))
    out = {}
    for name, t in tallies.items():
        covered = np.array(t.covered)
        inside, total = np.sum(np.array(t.pi_moved), axis=0)
        out[name] = CoverageSummary(
            name, n_rep, covered.mean(axis=0), np.array(t.std).mean(axis=0), np.array(t.error).std(axis=0),
            float(covered.mean()), float(np.mean(t.pi_force)), float(inside / total) if total else math.nan,
            float(np.mean(held)), t.n_warnings, t.seconds)
    return out
