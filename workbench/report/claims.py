"""The study's claims as tested statements: each claim a row with its statistic, its number, its 95 %
interval, the criterion it is held to and whether it passes, for the default model and for the
study's model as published, side by side.

The claims (the study's words, made testable):

- theta by terrain: the surface angle is 90 degrees on flat ground, below it downhill, above it uphill,
  so it orders the terrains (per-terrain median over frames, intervals from a bootstrap over runs);
- volume order: the perceived volume ranks the rocks as their true volumes do (Spearman rho of the
  per-rock median box volume against the simulator's truth; pass when rho = 1 or rho > 0.9);
- the force grows with volume and with the slope (the coefficient's 95 % interval above zero);
- the limit: rocks stop moving at the arm's force limit delta (the f_max at which a logistic fit of
  moved vs f_max, one row per run, gives 50 %, with its profile-likelihood interval, which spans the
  gap when moved and held runs do not overlap; pass when delta lies in it);
- position is insignificant (each position coefficient's 95 % interval contains zero).

The perception and outcome claims do not depend on a model (both columns show the same measurement).
The model claims are the default model's (``censored_bayes``: held rocks as lower bounds, its
uncertainty measured over runs) and the study's model (:data:`STUDY_FEATURES` in ``bayesian_ridge``:
every peak an exact target, every frame an independent sample), both refitted on every frame of the
selected runs' dataset. The study's intervals count frames as independent, so they are too narrow by
up to sqrt(frames per run); a bootstrap over runs gives its run-level intervals beside them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Final

import numpy as np
import numpy.typing as npt

from workbench.analysis import (
    VIF_COLLINEAR,
    Z95,
    FitConfig,
    WarningLog,
    coefficients,
    collect_warnings,
    fit_estimator,
    matrices,
    variance_inflation,
)
from workbench.core import AnalysisError
from workbench.report.context import DataTable, Section, format_number
from workbench.report.quality import QualityInputs
from workbench.report.style import NEGATIVE, colour

if TYPE_CHECKING:
    from workbench.report.figures import ReportFigure

__all__ = ["CLAIM_COLUMNS", "STUDY_FEATURES", "ClaimsInputs", "claims_figures", "claims_section",
           "study_fit_config"]

FloatArray = npt.NDArray[np.float64]
Rows = Sequence[Mapping[str, Any]]

STUDY_FEATURES: Final[tuple[str, ...]] = (
    "cx", "cy", "cz", "dx", "dy", "dz", "volume_m3", "shape_score", "theta_rad",
)
"""The study's record as model inputs: position, the box's width, height and length, volume, shape
and theta (shape as the invariant shape score the default model uses; the study's raw residual
depends on the rock's size and position). Volume is nearly the product of the box dimensions, so
its coefficient is not determined by the data (variance inflation above 10)."""

FLAT_TOLERANCE_DEG: Final = 2.0
"""How far from 90 degrees the flat-ground interval may reach."""
RHO_MIN: Final = 0.9
"""The rank correlation above which the volume order counts as reproduced."""
N_BOOT: Final = 200
"""Bootstrap replicates (over runs) of every bootstrap interval."""
_SLOPE_MAX: Final = 1000.0
"""The steepest logistic slope the limit's fit considers, per standard deviation of f_max: a step, for
moved and held runs that do not overlap."""
_PROFILE_POINTS: Final = 801
_CHI2_95: Final = 3.841458820694124
"""The 95 % point of the chi-squared distribution with one degree of freedom."""
POSITION_FEATURES: Final = ("cx", "cy", "cz")

CLAIM_COLUMNS: Final = (
    "claim", "statistic", "criterion", "source",
    "default_value", "default_lo95", "default_hi95", "default_pass",
    "study_value", "study_lo95", "study_hi95", "study_pass",
    "study_runs_lo95", "study_runs_hi95", "study_runs_pass",
)
"""The claims table: ``source`` is ``perception``, ``outcomes`` (neither depends on a model: both
columns hold the same measurement) or ``model``; ``default_*`` the default model's value, 95 %
interval and verdict, ``study_*`` the study's model's (its intervals as published, frames
independent), ``study_runs_*`` the study's model's interval and verdict with a bootstrap over runs."""

_COEF_COLUMNS: Final = ("model", "estimator", "interval", "feature", "coef", "std", "lo95", "hi95", "vif")


@dataclass(frozen=True)
class ClaimsInputs:
    """What the claims are tested on.

    ``theta`` / ``volume``: the target obstacle's θ (rad) by terrain and volume (m³) by rock, one row
    per frame of a valid labelled run (``run_id``, ``value``, ``grp``: as
    :func:`~workbench.report.slope_section` takes them); ``true_volumes``: rock -> its true volume
    (the simulator's truth; empty for field data); ``runs``: each run's ``run_id``, ``valid``,
    ``f_max_n`` and true ``outcome`` (``moved`` / ``not_moved`` / None) with its
    ``outcome_source``; ``model``: the default model's fit config and the selected runs' dataset
    (None: no dataset, ``model_problem`` says why)."""

    theta: Rows = ()
    volume: Rows = ()
    true_volumes: Mapping[str, float] = field(default_factory=dict)
    runs: Rows = ()
    model: QualityInputs | None = None
    model_problem: str | None = None


def study_fit_config(fit: FitConfig) -> FitConfig:
    """The study's model as published: ``bayesian_ridge`` on :data:`STUDY_FEATURES`, the random split
    (its metrics; the coefficients are of the fit on every frame), the other settings of ``fit``."""
    return replace(fit, estimator="bayesian_ridge", features=STUDY_FEATURES, split="random")


@dataclass
class _Claim:
    """One claim's row; ``values``: ``(value, lo95, hi95, pass)`` of the default model, of the study's
    model (as published) and of the study's with its run-level interval."""

    claim: str
    statistic: str
    criterion: str
    source: str
    default: tuple[float | None, float | None, float | None, bool | None]
    study: tuple[float | None, float | None, float | None, bool | None] | None = None
    study_runs: tuple[float | None, float | None, bool | None] | None = None

    def record(self) -> dict[str, Any]:
        study = self.study if self.study is not None else self.default
        runs = self.study_runs if self.study_runs is not None else (study[1], study[2], study[3])
        values = (self.claim, self.statistic, self.criterion, self.source, *self.default, *study, *runs)
        return dict(zip(CLAIM_COLUMNS, values, strict=True))


def _none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _verdict(lo: float, hi: float, test: Callable[[float, float], bool]) -> bool | None:
    return bool(test(lo, hi)) if math.isfinite(lo) and math.isfinite(hi) else None


def _by_run(rows: Rows, scale: float = 1.0) -> dict[str, dict[str, FloatArray]]:
    """Group -> run -> its finite values (times ``scale``)."""
    out: dict[str, dict[str, list[float]]] = {}
    for r in rows:
        v = r.get("value")
        if v is None or r.get("grp") is None or not math.isfinite(float(v)):
            continue
        out.setdefault(str(r["grp"]), {}).setdefault(str(r["run_id"]), []).append(float(v) * scale)
    return {g: {run: np.asarray(v) for run, v in runs.items()} for g, runs in out.items()}


def _boot_medians(runs: Mapping[str, FloatArray], rng: np.random.Generator, n_boot: int) -> FloatArray:
    """``n_boot`` medians of the frames of runs drawn with replacement."""
    arrays = list(runs.values())
    out = np.empty(n_boot)
    for b in range(n_boot):
        pick = rng.integers(0, len(arrays), len(arrays))
        out[b] = float(np.median(np.concatenate([arrays[i] for i in pick])))
    return out


def _interval(samples: FloatArray) -> tuple[float, float]:
    good = samples[np.isfinite(samples)]
    if not good.size:
        return math.nan, math.nan
    lo, hi = np.percentile(good, [2.5, 97.5])
    return float(lo), float(hi)


# ------------------------------------------------------------------------------------- perception


def _theta_claims(theta: Rows, rng: np.random.Generator, n_boot: int
                  ) -> tuple[list[_Claim], list[dict[str, Any]]]:
    groups = _by_run(theta, 180.0 / math.pi)
    summary: list[dict[str, Any]] = []
    boots: dict[str, FloatArray] = {}
    for terrain in sorted(groups):
        runs = groups[terrain]
        boots[terrain] = _boot_medians(runs, rng, n_boot)
        lo, hi = _interval(boots[terrain])
        summary.append({"terrain": terrain, "n_runs": len(runs),
                        "n_frames": sum(v.size for v in runs.values()),
                        "median_deg": float(np.median(np.concatenate(list(runs.values())))),
                        "lo95_deg": lo, "hi95_deg": hi})
    med = {r["terrain"]: r for r in summary}

    def one(terrain: str, claim: str, criterion: str, test: Callable[[float, float], bool]) -> _Claim:
        r = med.get(terrain)
        stat = f"median θ of the {terrain} frames (deg)"
        if r is None:
            return _Claim(claim, stat + f": no valid run labelled {terrain}", criterion, "perception",
                          (None, None, None, None))
        lo, hi = float(r["lo95_deg"]), float(r["hi95_deg"])
        return _Claim(claim, stat + f" ({r['n_runs']} runs, {r['n_frames']} frames)", criterion,
                      "perception", (float(r["median_deg"]), _none(lo), _none(hi), _verdict(lo, hi, test)))

    tol = FLAT_TOLERANCE_DEG
    claims = [
        one("flat", "θ is 90° on flat ground", f"95 % interval within 90 ± {tol:g}°",
            lambda lo, hi: lo >= 90.0 - tol and hi <= 90.0 + tol),
        one("downhill", "θ is below 90° downhill", "95 % interval below 90°", lambda _lo, hi: hi < 90.0),
        one("uphill", "θ is above 90° uphill", "95 % interval above 90°", lambda lo, _hi: lo > 90.0),
    ]
    order = ("downhill", "flat", "uphill")
    stat = "the smaller gap between neighbouring terrains' medians, flat − downhill and uphill − flat (deg)"
    if all(t in med for t in order):
        gap = min(med["flat"]["median_deg"] - med["downhill"]["median_deg"],
                  med["uphill"]["median_deg"] - med["flat"]["median_deg"])
        gaps = np.minimum(boots["flat"] - boots["downhill"], boots["uphill"] - boots["flat"])
        lo, hi = _interval(gaps)
        claims.append(_Claim("θ orders the terrains: downhill < flat < uphill", stat, "95 % interval above 0",
                             "perception", (gap, lo, hi, _verdict(lo, hi, lambda a, _b: a > 0))))
    else:
        claims.append(_Claim("θ orders the terrains: downhill < flat < uphill",
                             stat + ": needs runs of all three terrains", "95 % interval above 0",
                             "perception", (None, None, None, None)))
    return claims, summary


def _ranks(v: FloatArray) -> FloatArray:
    from scipy.stats import rankdata

    return np.asarray(rankdata(v), dtype=np.float64)


def _spearman(a: FloatArray, b: FloatArray) -> float:
    ra, rb = _ranks(a), _ranks(b)
    if ra.std() == 0 or rb.std() == 0:
        return math.nan
    return float(np.corrcoef(ra, rb)[0, 1])


def _volume_claim(volume: Rows, truth: Mapping[str, float], rng: np.random.Generator, n_boot: int
                  ) -> tuple[_Claim, list[dict[str, Any]]]:
    groups = _by_run(volume)
    rocks = sorted(g for g in groups if g in truth)
    claim, criterion = ("perceived volume ranks the rocks as their true volumes do",
                        f"ρ = 1 or ρ > {RHO_MIN:g}")
    summary = []
    boots = {}
    for rock in sorted(groups, key=lambda k: (k not in truth, truth.get(k, 0.0), k)):
        runs = groups[rock]
        boots[rock] = _boot_medians(runs, rng, n_boot)
        lo, hi = _interval(boots[rock])
        summary.append({"rock": rock, "n_runs": len(runs), "median_m3": float(np.median(np.concatenate(
            list(runs.values())))), "lo95_m3": lo, "hi95_m3": hi, "true_m3": truth.get(rock)})
    if len(rocks) < 3:
        why = ("no true rock volume is known (no simulator truth)" if not rocks else
               f"only {len(rocks)} rock(s) with a true volume; a rank order needs 3 or more")
        return _Claim(claim, f"Spearman ρ of per-rock median box volume vs true volume: {why}", criterion,
                      "perception", (None, None, None, None)), summary
    med = {r["rock"]: r["median_m3"] for r in summary}
    true = np.array([truth[k] for k in rocks])
    rho = _spearman(np.array([med[k] for k in rocks]), true)
    rhos = np.array([_spearman(np.array([boots[k][b] for k in rocks]), true) for b in range(n_boot)])
    lo, hi = _interval(rhos)
    passed = None if not math.isfinite(rho) else bool(rho >= 1.0 - 1e-12 or rho > RHO_MIN)
    stat = f"Spearman ρ of the per-rock median box volume vs the true volume ({len(rocks)} rocks)"
    return _Claim(claim, stat, criterion, "perception", (_none(rho), _none(lo), _none(hi), passed)), summary


# --------------------------------------------------------------------------------------- outcomes


def _profile(f: FloatArray, y: FloatArray, f50: FloatArray, slope_max: float
             ) -> tuple[FloatArray, FloatArray]:
    """For each 50 % point of ``f50`` (k,), the largest log likelihood of a logistic fit
    P(moved) = 1 / (1 + exp(-b (f_max - f50))) over the slope b (per N, within ``± slope_max``) and
    that slope: Newton's method with step halving (the log likelihood is concave in b), for every
    point at once."""
    from scipy.special import expit

    z = f[None, :] - f50[:, None]

    def loglik(b: FloatArray) -> FloatArray:
        eta = b[:, None] * z
        return np.asarray(np.sum(y * eta - np.logaddexp(0.0, eta), axis=1), dtype=np.float64)

    b = np.zeros(f50.size)
    ll = loglik(b)
    for _ in range(200):
        prob = expit(b[:, None] * z)
        grad = np.sum((y - prob) * z, axis=1)
        curv = np.sum(prob * (1.0 - prob) * z * z, axis=1) + 1e-300
        step = grad / curv
        t = np.ones_like(b)
        new = np.clip(b + step, -slope_max, slope_max)
        new_ll = loglik(new)
        for _ in range(30):  # halve the steps that lower the likelihood
            worse = new_ll < ll - 1e-12
            if not worse.any():
                break
            t = np.where(worse, t / 2.0, t)
            new = np.where(worse, np.clip(b + t * step, -slope_max, slope_max), new)
            new_ll = np.where(worse, loglik(new), new_ll)
        converged = np.abs(new_ll - ll) < 1e-10
        b, ll = new, np.maximum(new_ll, ll)
        if converged.all():
            break
    return ll, b


def _limit_fit(f: FloatArray, moved: npt.NDArray[np.bool_]) -> tuple[float, float, float, float]:
    """The f_max (N) at which a logistic fit of P(moved) on f_max (one row per run) gives 50 %, its
    95 % profile-likelihood interval (where twice the drop of the profile log likelihood stays
    within 3.84) and the fit's slope (per N). When the moved and held runs are separated the data
    cannot place the 50 % point within the gap: the likelihood is flat there, so the interval spans
    the gap and the point is its middle. NaN when every run moved or every one held."""
    if moved.all() or not moved.any():
        return math.nan, math.nan, math.nan, math.nan
    y = moved.astype(np.float64)
    slope_max = _SLOPE_MAX / (float(f.std()) or 1.0)
    grid = np.linspace(float(f.min()), float(f.max()), _PROFILE_POINTS)
    prof = _profile(f, y, grid, slope_max)[0]
    top = float(prof.max())
    inside = grid[prof >= top - 0.5 * _CHI2_95]
    best = grid[prof >= top - 1e-6]
    f50 = 0.5 * (float(best.min()) + float(best.max()))
    slope = float(_profile(f, y, np.array([f50]), slope_max)[1][0])
    return f50, float(inside.min()), float(inside.max()), slope


def _limit_claim(runs: Rows, delta_n: float) -> tuple[_Claim, list[dict[str, Any]], dict[str, Any]]:
    used = [r for r in runs if r.get("valid", True) and r.get("outcome") in ("moved", "not_moved")
            and r.get("f_max_n") is not None and math.isfinite(float(r["f_max_n"]))]
    d = format_number(delta_n)
    claim = f"rocks stop moving at the arm's limit δ = {d} N"
    stat = "the f_max at which P(moved) = 50 % (logistic fit over runs, profile-likelihood interval, N)"
    criterion = f"δ = {d} N within the 95 % interval"
    table = [{"run_id": r["run_id"], "f_max_n": float(r["f_max_n"]), "outcome": r["outcome"],
              "outcome_source": r.get("outcome_source")} for r in used]
    f = np.array([r["f_max_n"] for r in table], dtype=np.float64)
    moved = np.array([r["outcome"] == "moved" for r in table], dtype=bool)
    fit: dict[str, Any] = {"n_moved": int(moved.sum()), "n_held": int((~moved).sum()),
                           "max_moved_n": float(f[moved].max()) if moved.any() else None,
                           "min_held_n": float(f[~moved].min()) if (~moved).any() else None}
    f50, lo, hi, b = _limit_fit(f, moved) if f.size else (math.nan,) * 4
    if not math.isfinite(f50):
        why = ("no run with both f_max and an outcome" if not f.size else
               "every run moved" if moved.all() else "every run held")
        return _Claim(claim, f"{stat}: {why}", criterion, "outcomes", (None, None, None, None)), table, fit
    fit.update({"f50_n": f50, "lo95_n": lo, "hi95_n": hi, "intercept": -b * f50, "slope_per_n": b})
    sources = sorted({str(r["outcome_source"]) for r in table})
    stat += (f" ({fit['n_moved']} moved, {fit['n_held']} held; largest moved f_max "
             f"{format_number(fit['max_moved_n'])} N, smallest held {format_number(fit['min_held_n'])} N; "
             f"outcome from {', '.join(sources)})")
    return _Claim(claim, stat, criterion, "outcomes",
                  (f50, lo, hi, _verdict(lo, hi, lambda x, y: x <= delta_n <= y))), table, fit


# ------------------------------------------------------------------------------------------ models


@dataclass(frozen=True)
class _Fit:
    """One model's coefficients (N per sd of the feature) by feature: ``(coef, std, lo95, hi95)``
    from its posterior, ``boot``: the bootstrap-over-runs ``(lo95, hi95)`` (study only), ``vif``."""

    config: FitConfig
    coef: Mapping[str, tuple[float, float, float, float]]
    vif: Mapping[str, float]
    boot: Mapping[str, tuple[float, float]] = field(default_factory=dict)


def _fit_model(config: FitConfig, inputs: QualityInputs, log: WarningLog, label: str) -> _Fit:
    data = matrices(inputs.table, config.features, config.target)
    if data.x.shape[0] < 2:
        raise AnalysisError(f"{data.x.shape[0]} frame(s) with every feature of {label}")
    with collect_warnings(log, label):
        pipe = fit_estimator(config, data.x, data.y, data.censored, data.groups)
    coefs, _ = coefficients(pipe, config.features)
    vif = variance_inflation(data.x)
    out = {k: (c.coef, c.std, c.coef - Z95 * c.std, c.coef + Z95 * c.std) for k, c in coefs.items()}
    return _Fit(config, out, {k: float(v) for k, v in zip(config.features, vif, strict=True)})


def _run_bootstrap(fit: _Fit, inputs: QualityInputs, rng: np.random.Generator, n_boot: int
                   ) -> dict[str, tuple[float, float]]:
    """The 95 % percentile interval of each coefficient of a ``bayesian_ridge`` fit (N per sd of the
    feature over every frame) when runs, not frames, are drawn with replacement.

    Each replicate is the study's pipeline refitted on the drawn runs' frames: standardised and
    centred on them, then ``BayesianRidge``'s evidence iterations (MacKay's updates of the noise and
    prior precisions, its defaults, starting point and stopping rule), computed for all replicates
    at once from each run's sums of squares and products instead of refitting on the rows."""
    config = fit.config
    data = matrices(inputs.table, config.features, config.target)
    codes = np.unique(data.groups, return_inverse=True)[1].reshape(-1)
    n_runs, d = int(codes.max()) + 1 if codes.size else 0, data.x.shape[1]
    if n_runs < 2:
        return {}
    x, y = data.x, data.y
    n_r = np.bincount(codes, minlength=n_runs).astype(np.float64)
    sx = np.zeros((n_runs, d))
    np.add.at(sx, codes, x)
    sy = np.bincount(codes, weights=y, minlength=n_runs)
    syy = np.bincount(codes, weights=y * y, minlength=n_runs)
    sxx = np.zeros((n_runs, d, d))
    np.add.at(sxx, codes, x[:, :, None] * x[:, None, :])
    sxy = np.zeros((n_runs, d))
    np.add.at(sxy, codes, x * y[:, None])
    counts = np.stack([np.bincount(rng.integers(0, n_runs, n_runs), minlength=n_runs) for _ in range(n_boot)])
    counts = counts.astype(np.float64)
    n = counts @ n_r
    mx = (counts @ sx) / n[:, None]
    my = (counts @ sy) / n
    yy = counts @ syy - n * my * my
    cxx = np.einsum("br,rij->bij", counts, sxx) - n[:, None, None] * mx[:, :, None] * mx[:, None, :]
    cxy = counts @ sxy - n[:, None] * mx * my[:, None]
    sd = np.sqrt(np.clip(np.diagonal(cxx, axis1=1, axis2=2) / n[:, None], 0.0, None))
    sd = np.where(sd > 0, sd, 1.0)  # a constant feature: the scaler leaves it unscaled
    w = _bayesian_ridge_coef(cxx / (sd[:, :, None] * sd[:, None, :]), cxy / sd, yy, n)
    scale = x.std(axis=0)
    samples = w / sd * scale  # per unit of the feature, then per sd of it over every frame
    return {k: _interval(samples[:, j]) for j, k in enumerate(config.features)}


def _bayesian_ridge_coef(xx: FloatArray, xy: FloatArray, yy: FloatArray, n: FloatArray) -> FloatArray:
    """``BayesianRidge``'s coefficients (b, d) for each of b centred problems given by X'X (b, d, d),
    X'y (b, d), y'y (b,) and the row count (b,): sklearn's evidence loop (at most 300 iterations,
    stop when the coefficients change by less than 1e-3 in sum, hyperpriors 1e-6), vectorised."""
    hyper, tol = 1e-6, 1e-3
    eig, vec = np.linalg.eigh(xx)
    eig = np.clip(eig, 0.0, None)
    proj = np.einsum("bji,bj->bi", vec, xy)  # X'y in the eigenbasis

    def coef(alpha: FloatArray, lam: FloatArray) -> tuple[FloatArray, FloatArray]:
        c = proj / (eig + (lam / alpha)[:, None])
        w = np.einsum("bij,bj->bi", vec, c)
        sse = yy - 2.0 * np.einsum("bi,bi->b", c, proj) + np.einsum("bi,bi->b", c * c, eig)
        return w, np.clip(sse, 0.0, None)

    alpha = 1.0 / (yy / n + np.finfo(np.float64).eps)
    lam = np.ones_like(alpha)
    done = np.zeros(alpha.shape, dtype=bool)
    old = np.zeros_like(xy)
    for it in range(300):
        w, sse = coef(alpha, lam)
        gamma = np.sum(alpha[:, None] * eig / (lam[:, None] + alpha[:, None] * eig), axis=1)
        active = ~done
        lam = np.where(active, (gamma + 2 * hyper) / (np.sum(w * w, axis=1) + 2 * hyper), lam)
        alpha = np.where(active, (n - gamma + 2 * hyper) / (sse + 2 * hyper), alpha)
        if it:
            done |= active & (np.sum(np.abs(old - w), axis=1) < tol)
        old = w
        if done.all():
            break
    return coef(alpha, lam)[0]


def _coef_claims(default: _Fit | None, study: _Fit | None, why: str | None) -> list[_Claim]:
    def side(fit: _Fit | None, feature: str, test: Callable[[float, float], bool]
             ) -> tuple[float | None, float | None, float | None, bool | None]:
        if fit is None or feature not in fit.coef:
            return None, None, None, None
        c, _s, lo, hi = fit.coef[feature]
        return _none(c), _none(lo), _none(hi), _verdict(lo, hi, test)

    def runs(fit: _Fit | None, feature: str, test: Callable[[float, float], bool]
             ) -> tuple[float | None, float | None, bool | None]:
        if fit is None or feature not in fit.boot:
            return None, None, None
        lo, hi = fit.boot[feature]
        return _none(lo), _none(hi), _verdict(lo, hi, test)

    above: Callable[[float, float], bool] = lambda lo, _hi: lo > 0  # noqa: E731
    spans: Callable[[float, float], bool] = lambda lo, hi: lo <= 0 <= hi  # noqa: E731
    wanted = [("volume_m3", "the force grows with volume", above, "95 % interval above 0"),
              ("theta_rad", "the force grows with the slope θ", above, "95 % interval above 0"),
              *[(p, f"position does not matter: {p}", spans, "95 % interval contains 0")
                for p in POSITION_FEATURES]]
    out = []
    for feature, claim, test, criterion in wanted:
        stat = f"coefficient of {feature} (N per standard deviation of the feature)"
        if why is not None:
            stat += f": {why}"
        else:
            missing = [name for name, f in (("default", default), ("study", study))
                       if f is None or feature not in f.coef]
            if missing:
                stat += f" ({' and '.join(missing)} model without {feature})"
        out.append(_Claim(claim, stat, criterion, "model", side(default, feature, test),
                          side(study, feature, test), runs(study, feature, test)))
    return out


def _coef_rows(default: _Fit | None, study: _Fit | None) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for model, fit in (("default", default), ("study", study)):
        if fit is None:
            continue
        kind = "run-level" if model == "default" else "frames independent"
        for feature, (c, s, lo, hi) in fit.coef.items():
            rows.append({"model": model, "estimator": fit.config.estimator, "interval": kind,
                         "feature": feature, "coef": c, "std": s, "lo95": lo, "hi95": hi,
                         "vif": fit.vif.get(feature)})
            if feature in fit.boot:
                blo, bhi = fit.boot[feature]
                rows.append({"model": model, "estimator": fit.config.estimator, "interval": "run bootstrap",
                             "feature": feature, "coef": c, "std": None, "lo95": blo, "hi95": bhi,
                             "vif": fit.vif.get(feature)})
    return rows


# ----------------------------------------------------------------------------------------- section


def claims_section(inputs: ClaimsInputs, *, delta_n: float, n_boot: int = N_BOOT, seed: int = 0) -> Section:
    """The claims table (:data:`CLAIM_COLUMNS`), the tables behind its figure and one verdict line
    per claim; ``n_boot`` bootstrap replicates over runs, drawn with ``seed``."""
    outcomes = any(r.get("outcome") in ("moved", "not_moved") and r.get("f_max_n") is not None
                   for r in inputs.runs)
    if not inputs.theta and not inputs.volume and not outcomes and inputs.model is None:
        return Section("claims", "The study's claims, tested.",
                       missing=inputs.model_problem or "no labelled run with features or pushes")
    rng = np.random.default_rng(seed)
    theta_claims, theta_rows = _theta_claims(inputs.theta, rng, n_boot)
    volume_claim, volume_rows = _volume_claim(inputs.volume, inputs.true_volumes, rng, n_boot)
    limit_claim, limit_rows, limit_fit = _limit_claim(inputs.runs, delta_n)
    log = WarningLog()
    default = study = None
    why = inputs.model_problem if inputs.model is None else None
    n_frames = n_runs = 0
    if inputs.model is not None:
        try:
            default = _fit_model(inputs.model.fit, inputs.model, log, "the default model")
            study_cfg = study_fit_config(inputs.model.fit)
            study = _fit_model(study_cfg, inputs.model, log, "the study's model")
            study = replace(study, boot=_run_bootstrap(study, inputs.model, rng, n_boot))
            n_frames, n_runs = inputs.model.table.num_rows, inputs.model.n_runs
        except (AnalysisError, ValueError, np.linalg.LinAlgError) as err:
            why = f"the models could not be fitted ({err})"
            default = study = None
    coef_claims = _coef_claims(default, study, why)
    claims = [*theta_claims, volume_claim, *coef_claims[:2], limit_claim, *coef_claims[2:]]
    records = [c.record() for c in claims]
    default_name = inputs.model.fit.estimator if inputs.model is not None else "censored_bayes"
    verdicts = ("default_pass", "study_pass", "study_runs_pass")
    passed = {k: sum(r[k] is True for r in records) for k in verdicts}
    tested = {k: sum(r[k] is not None for r in records) for k in passed}
    caption = (
        f"Each claim of the study as a tested statement: its statistic, value, 95 % interval and "
        f"criterion, for the default model ({default_name}: held rocks as lower bounds of the force "
        f"they need, uncertainty measured over runs) and the study's model as published (bayesian_ridge on "
        f"{', '.join(STUDY_FEATURES)}: every peak an exact target, every frame an independent sample), "
        f"both refitted on every frame of the selected runs' dataset"
        + (f" ({n_frames} frames of {n_runs} runs)" if n_frames else "")
        + ". The perception and outcome claims do not depend on a model: both columns show the same "
        f"measurement, with bootstrap intervals over runs ({n_boot} replicates; the limit's: the "
        "profile-likelihood interval of a logistic fit with one row per run). Coefficients are "
        "standardised (N per standard deviation of the feature over the frames). The study's model "
        "counts the near-identical frames of a run as independent samples, so its intervals "
        "(study_lo95, study_hi95) are too narrow by up to sqrt(frames per run); study_runs_* give its "
        "interval and verdict when runs, not frames, are resampled. Passed: "
        f"default {passed['default_pass']} of {tested['default_pass']}, study's model "
        f"{passed['study_pass']} of {tested['study_pass']} as published, {passed['study_runs_pass']} "
        f"of {tested['study_runs_pass']} with run-level intervals."
    )
    notes = [_verdict_line(r) for r in records]
    if study is not None and "volume_m3" in study.coef:
        vif = study.vif.get("volume_m3", math.nan)
        notes.append(
            f"The study's model puts volume at {format_number(study.coef['volume_m3'][0])} N per sd "
            f"(variance inflation {format_number(vif)}"
            + (": volume is nearly the product of the box dimensions it also gets, so how the size "
               "effect is shared among them, and the sign of volume's own coefficient, is not "
               "determined by the data" if vif > VIF_COLLINEAR else "")
            + "); the default model, without the box dimensions and with held rocks as lower bounds, "
            "puts it at "
            + (f"{format_number(default.coef['volume_m3'][0])} N per sd." if default is not None
               and "volume_m3" in default.coef else "n/a."))
    notes += list(log.lines())
    return Section(
        "claims",
        caption,
        (
            DataTable.from_records("claims", CLAIM_COLUMNS, records),
            DataTable.from_records("coefficients", _COEF_COLUMNS, _coef_rows(default, study)),
            DataTable.from_records("theta_by_terrain", ("terrain", "n_runs", "n_frames", "median_deg",
                                                        "lo95_deg", "hi95_deg"), theta_rows),
            DataTable.from_records("volume_by_rock", ("rock", "n_runs", "median_m3", "lo95_m3", "hi95_m3",
                                                      "true_m3"), volume_rows),
            DataTable.from_records("limit_runs", ("run_id", "f_max_n", "outcome", "outcome_source"),
                                   limit_rows),
            DataTable.from_records("limit_fit", ("n_moved", "n_held", "max_moved_n", "min_held_n", "f50_n",
                                                 "lo95_n", "hi95_n", "intercept", "slope_per_n"),
                                   [limit_fit]),
        ),
        notes=tuple(notes),
        facts={"delta_n": delta_n, "n_boot": n_boot, **{f"n_{k}": v for k, v in passed.items()}},
    )


def _mark(ok: object) -> str:
    return "pass" if ok is True else "FAIL" if ok is False else "n/a"


def _number(value: object, lo: object, hi: object) -> str:
    return f"{format_number(value)} [{format_number(lo)}, {format_number(hi)}]"


def _verdict_line(r: Mapping[str, Any]) -> str:
    """One claim in a sentence: its verdicts and numbers for both models."""
    head = f"{r['claim']} ({r['criterion']}): "
    if r["default_value"] is None and r["study_value"] is None:
        return head + f"n/a: {r['statistic']}."
    if r["source"] != "model":
        return head + f"{_mark(r['default_pass'])}, " + _number(r["default_value"], r["default_lo95"],
                                                                 r["default_hi95"]) + "."
    return head + (
        f"default model {_mark(r['default_pass'])}, "
        f"{_number(r['default_value'], r['default_lo95'], r['default_hi95'])}; study's model "
        f"{_mark(r['study_pass'])}, {_number(r['study_value'], r['study_lo95'], r['study_hi95'])} as "
        f"published, {_mark(r['study_runs_pass'])} over runs "
        f"[{format_number(r['study_runs_lo95'])}, {format_number(r['study_runs_hi95'])}]."
    )


# ------------------------------------------------------------------------------------------ figure


def _f(v: object) -> float:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else math.nan


def claims_figures(section: Section) -> list[ReportFigure]:
    """Four panels: θ by terrain against 90°, perceived against true volume per rock, the
    coefficients the model claims test (both models, their intervals against zero), and moved /
    held runs along f_max with the logistic fit's 50 % point and δ."""
    from matplotlib.figure import Figure

    from workbench.report.figures import ReportFigure

    fig = Figure(figsize=(10.5, 7.0), layout="constrained")
    (ax1, ax2), (ax3, ax4) = fig.subplots(2, 2)
    _theta_panel(ax1, section.table("theta_by_terrain"))
    _volume_panel(ax2, section.table("volume_by_rock"))
    _coef_panel(ax3, section.table("coefficients"))
    delta_n = _f(section.facts.get("delta_n"))
    _limit_panel(ax4, section.table("limit_runs"), section.table("limit_fit"), delta_n)
    return [ReportFigure("claims", "The study's claims: the numbers behind each verdict", fig)]


def _theta_panel(ax: Any, t: DataTable) -> None:
    recs = t.records()
    x = np.arange(len(recs))
    med = np.array([_f(r["median_deg"]) for r in recs])
    lo = np.array([_f(r["lo95_deg"]) for r in recs])
    hi = np.array([_f(r["hi95_deg"]) for r in recs])
    ax.axhspan(90.0 - FLAT_TOLERANCE_DEG, 90.0 + FLAT_TOLERANCE_DEG, color="#DDDDDD", linewidth=0,
               label=f"90 ± {FLAT_TOLERANCE_DEG:g}°")
    ax.axhline(90.0, color="black", linestyle="--", linewidth=1.0)
    if recs:
        ax.errorbar(x, med, yerr=[np.nan_to_num(med - lo), np.nan_to_num(hi - med)], fmt="o", color=colour(0),
                    capsize=4, label="median, 95 % interval (runs)")
    ax.set_xticks(x, [str(r["terrain"]) for r in recs])
    ax.set_ylabel("θ (deg)")
    ax.set_title("θ by terrain")
    _legend_below(ax)


def _volume_panel(ax: Any, t: DataTable) -> None:
    recs = [r for r in t.records() if _f(r["true_m3"]) > 0 and _f(r["median_m3"]) > 0]
    ax.set_title("Perceived vs true volume per rock")
    ax.set_xlabel("true volume (m³)")
    ax.set_ylabel("median box volume (m³)")
    if not recs:
        ax.text(0.5, 0.5, "no true volume known", transform=ax.transAxes, ha="center", va="center")
        return
    true = np.array([_f(r["true_m3"]) for r in recs])
    med = np.array([_f(r["median_m3"]) for r in recs])
    lo = np.array([_f(r["lo95_m3"]) for r in recs])
    hi = np.array([_f(r["hi95_m3"]) for r in recs])
    for i, r in enumerate(recs):
        ax.errorbar([true[i]], [med[i]], yerr=[[max(med[i] - lo[i], 0.0)], [max(hi[i] - med[i], 0.0)]],
                    fmt="o", color=colour(i), capsize=3, label=str(r["rock"]))
    span = np.array([min(true.min(), med.min()) / 1.5, max(true.max(), med.max()) * 1.5])
    ax.plot(span, span, color="black", linestyle="--", linewidth=1.0, label="perceived = true")
    ax.set_xscale("log")
    ax.set_yscale("log")
    _legend_below(ax, ncols=4)


def _coef_panel(ax: Any, t: DataTable) -> None:
    features = [f for f in ("volume_m3", "theta_rad", *POSITION_FEATURES) if f in set(t.column("feature"))]
    kinds = (("default", "run-level", "default model (run-level)"),
             ("study", "frames independent", "study's model (frames independent)"),
             ("study", "run bootstrap", "study's model (run bootstrap)"))
    recs = t.records()
    y = np.arange(len(features))[::-1].astype(float)
    for j, (model, kind, label) in enumerate(kinds):
        pts = [(i, r) for i, f in enumerate(features) for r in recs
               if r["feature"] == f and r["model"] == model and r["interval"] == kind]
        if not pts:
            continue
        yy = np.array([y[i] + 0.25 - 0.25 * j for i, _ in pts])
        c = np.array([_f(r["coef"]) for _, r in pts])
        lo = np.array([_f(r["lo95"]) for _, r in pts])
        hi = np.array([_f(r["hi95"]) for _, r in pts])
        ax.errorbar(c, yy, xerr=[np.nan_to_num(c - lo), np.nan_to_num(hi - c)], fmt="os^"[j],
                    color=colour(j), capsize=3, label=label, markersize=5)
    ax.axvline(0.0, color="black", linewidth=0.8)
    ax.set_xscale("symlog", linthresh=2.0)
    ax.margins(x=0.08)
    ax.set_yticks(y, features)
    ax.set_xlabel("coefficient (N per sd; symlog axis), 95 % interval")
    ax.set_title("Model claims: coefficients against zero")
    _legend_below(ax, ncols=2)


def _limit_panel(ax: Any, runs: DataTable, fit: DataTable, delta_n: float) -> None:
    from scipy.special import expit

    recs = runs.records()
    rng = np.random.default_rng(0)  # vertical jitter only, so the points of equal outcome separate
    for k, (outcome, label) in enumerate((("moved", "moved"), ("not_moved", "held"))):
        f = np.array([_f(r["f_max_n"]) for r in recs if r["outcome"] == outcome])
        ax.plot(f, np.full(f.size, 1.0 - k) + rng.uniform(-0.06, 0.06, f.size), "o", color=colour(k),
                alpha=0.6, markersize=4, label=f"{label} ({f.size} runs)")
    row = fit.records()[0] if fit.n_rows else {}
    a, b = _f(row.get("intercept")), _f(row.get("slope_per_n"))
    if recs and math.isfinite(a) and math.isfinite(b):
        f_all = np.array([_f(r["f_max_n"]) for r in recs])
        grid = np.linspace(float(np.nanmin(f_all)), float(np.nanmax(f_all)), 200)
        ax.plot(grid, expit(a + b * grid), color="black", linewidth=1.2,
                label="logistic P(moved)")
        f50, lo, hi = _f(row.get("f50_n")), _f(row.get("lo95_n")), _f(row.get("hi95_n"))
        ax.axvspan(lo, hi, color="#DDDDDD", linewidth=0,
                   label=f"50 % point {format_number(f50)} N, its 95 % interval")
    if math.isfinite(delta_n):
        ax.axvline(delta_n, color=NEGATIVE, linestyle="--", linewidth=1.2, label=f"δ = {delta_n:g} N")
    ax.set_yticks([0.0, 1.0], ["held", "moved"])
    ax.set_ylim(-0.25, 1.25)
    ax.set_xlabel("run f_max (N)")
    ax.set_title("Where rocks stop moving")
    _legend_below(ax, ncols=3)


def _legend_below(ax: Any, ncols: int = 2) -> None:
    """The panel's legend under its x label, off the data."""
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncols=ncols, fontsize=7)
