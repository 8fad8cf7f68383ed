"""Calibration by ensemble likelihood: a posterior of the twin's friction (and mass scale) over a campaign.

Fitting one twin's trajectory by its RMSE is the wrong objective for pushes that slide or tip: the
trajectory is chaotic (issue 8), so the error surface is rugged and its minimum says little. This
module asks instead how likely the logged push is under the ensemble a parameter value predicts, and
combines that over every run of a campaign:

- **Per run** (:func:`ensemble_loglik`): K twins drawn about the parameter value ``theta``
  (:func:`~workbench.replay.ensemble.draw_members`: each push's own friction scatters about
  ``theta`` by the prior's ``mu_sigma``, the mass by its ``mass_sigma``, the pose within its
  uncertainty) replay the logged command. The likelihood factors as P(outcome) p(force | outcome).
  The logged outcome is scored by ``p = (n_moved + 1/2) / (K + 1)`` (moved) or ``1 - p`` (held):
  never 0 or 1 for a finite ensemble. The log's peak and plateau force are scored by a kernel
  density of the members with the logged outcome (all members when fewer than two have it): one
  Gaussian per member (:func:`kde_loglik`), its width a robust Silverman bandwidth of the members plus
  ``floor_n`` in quadrature (the sensor and the 50 ms average; it keeps a collapsed ensemble from
  scoring the log against zero spread). Why not one Gaussian of the members' mean and covariance
  (Wood's synthetic likelihood, :func:`synthetic_loglik`): the twins of a push near a threshold are
  two populations, e.g. most held at the 20 N cap while two tip over below the moved threshold with
  11 N plateaus; one Gaussian then scores the logged 20 N as unlikely and, on a campaign simulated
  at friction 0.55, pulled the estimate 9 % high (0.60); so did scoring held logs against twins
  that slid.
  The members of a run use the same random draws at every ``theta`` (common random numbers), so
  the likelihood is a smooth function of ``theta`` rather than a noisy one.
- **Campaign**: the log-likelihoods of the runs add (the pushes are independent experiments); the
  prior is flat in ``log theta`` over the bounds (in ``theta`` for a parameter whose lower bound is
  0), so the posterior is the normalised likelihood.
- **Search** (:func:`calibrate_likelihood`): a coarse grid over the bounds, then grids of half the
  spacing about the best point until the spacing is below ``resolution`` (in one dimension each
  halving costs two new points). One parameter: the posterior is integrated on a fine grid through
  a monotone (PCHIP) interpolation of the log posterior at the evaluated points, giving its mean,
  standard deviation, 95 % interval and mode. Several parameters: a Laplace approximation, a
  quadratic fitted to the log posterior at the points of the two finest grids.

A run that cannot be replayed at some ``theta`` (a cloud twin's rock does not settle at a low
friction, say) is scored there by the lowest log-likelihood it has anywhere (a conservative
stand-in); a run that replays nowhere is left out and named.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from workbench.core import ConfigError, ReplayError, SimError
from workbench.replay.band import EnsembleSummary, ensemble_summary
from workbench.replay.ensemble import MemberRun, draw_members, member_rng, run_members
from workbench.replay.params import (
    CALIBRATABLE,
    NOMINAL_PRIORS,
    EnsemblePriors,
    ReplayParams,
    calibration_names,
)
from workbench.replay.session import ReplayCase, ReplayOutcome, outcome_maker, prepare_twin

__all__ = [
    "LIKELIHOOD_FLOOR_N",
    "LikelihoodEvaluator",
    "LikelihoodStep",
    "Posterior",
    "RunLikelihood",
    "calibrate_likelihood",
    "ensemble_loglik",
    "kde_loglik",
    "outcome_loglik",
    "synthetic_loglik",
]

FloatArray = npt.NDArray[np.float64]

LIKELIHOOD_FLOOR_N = 0.5
"""Standard deviation (N) added in quadrature to the ensemble's spread of peak and plateau."""


@dataclass(frozen=True)
class RunLikelihood:
    """One run's log-likelihood at one parameter point (NaN when it could not be replayed there):
    ``force`` (peak and plateau) and ``outcome`` parts, the members compared, their ``p_moved``,
    the logged values, and the ensemble's summary (band, coverage, CRPS) when there was one."""

    run_id: str
    loglik: float
    force: float
    outcome: float
    k: int
    p_moved: float
    moved_log: bool | None
    peak_log_n: float
    plateau_log_n: float
    message: str = ""
    summary: EnsembleSummary | None = None


def synthetic_loglik(sim: npt.ArrayLike, observed: npt.ArrayLike,
                     floor_n: float = LIKELIHOOD_FLOOR_N) -> float:
    """Gaussian synthetic log-likelihood of ``observed`` (d,) under members ``sim`` (k, d): the
    members' mean and covariance (``ddof=1``; none for one member) plus ``floor_n**2`` on the diagonal."""
    x = np.atleast_2d(np.asarray(sim, dtype=np.float64))
    y = np.asarray(observed, dtype=np.float64).ravel()
    if x.shape[1] != y.size:
        raise ReplayError(f"members have {x.shape[1]} statistics, the log {y.size}")
    cov = (np.cov(x, rowvar=False, ddof=1).reshape(y.size, y.size) if x.shape[0] > 1
           else np.zeros((y.size, y.size)))
    cov = cov + (floor_n**2) * np.eye(y.size)
    d = y - x.mean(axis=0)
    sign, logdet = np.linalg.slogdet(2.0 * math.pi * cov)
    if sign <= 0:
        return float("-inf")
    return float(-0.5 * (d @ np.linalg.solve(cov, d) + logdet))


def kde_loglik(sim: npt.ArrayLike, observed: npt.ArrayLike, floor_n: float = LIKELIHOOD_FLOOR_N) -> float:
    """Log-density of ``observed`` (d,) under the members ``sim`` (k, d) as a kernel density: one
    Gaussian per member, per statistic a bandwidth ``sqrt(h**2 + floor_n**2)`` with ``h`` Silverman's
    rule on a robust spread (``1.06 * 1.4826 MAD * k**(-1/5)``, 0 for one member). Unlike one
    Gaussian of the members' mean and spread it keeps an ensemble's two modes apart: a push whose
    twins mostly hold at the cap while a few tip over scores a log at the cap by the share there."""
    x = np.atleast_2d(np.asarray(sim, dtype=np.float64))
    y = np.asarray(observed, dtype=np.float64).ravel()
    if x.shape[1] != y.size:
        raise ReplayError(f"members have {x.shape[1]} statistics, the log {y.size}")
    k = x.shape[0]
    if k > 1:
        # The spread of the members' majority: the median absolute deviation (as a normal sd), so a
        # minority mode (two twins that tipped) does not widen every member's kernel.
        mad = 1.4826 * np.median(np.abs(x - np.median(x, axis=0)), axis=0)
        h = 1.06 * mad * k ** (-0.2)
    else:
        h = np.zeros(y.size)
    b2 = h**2 + floor_n**2
    logs = -0.5 * (((y - x) ** 2) / b2 + np.log(2.0 * math.pi * b2)).sum(axis=1)
    top = float(logs.max())
    return top + math.log(float(np.exp(logs - top).mean()))


def outcome_loglik(moved_sim: Sequence[bool], moved_log: bool | None) -> float:
    """Log-probability of the logged outcome under the members' (0 when the outcome is unknown)."""
    if moved_log is None or not moved_sim:
        return 0.0
    p = (sum(bool(m) for m in moved_sim) + 0.5) / (len(moved_sim) + 1.0)
    return math.log(p if moved_log else 1.0 - p)


def _score(case: ReplayCase, run: MemberRun, params: ReplayParams, k: int, seed: int,
           floor_n: float, summarise: bool) -> RunLikelihood:
    comps = run.comparisons
    peak_log = float(np.median([c.peak_log_n for c in comps]))
    plateau_log = float(np.median([c.plateau_log_n for c in comps]))
    sim = np.array([[c.peak_sim_n, c.plateau_sim_n] for c in comps])
    # p(force, outcome) = P(outcome) p(force | outcome): the logged force is scored against the twins
    # whose rock did what the logged rock did (a held push's 20 N is not averaged with the twins that
    # slid at a low friction draw), when at least two did; else against every twin.
    same = np.array([m == case.log.moved for m in run.moved], dtype=bool)
    if case.log.moved is not None and np.count_nonzero(same) >= 2:
        sim = sim[same]
    force = kde_loglik(sim, [peak_log, plateau_log], floor_n)
    outcome = outcome_loglik(run.moved, case.log.moved)
    summary = None
    if summarise:
        try:
            summary = ensemble_summary(comps, run.moved, params, k_drawn=k, seed=seed, indices=run.indices)
        except ReplayError:
            summary = None
    return RunLikelihood(case.run_id, force + outcome, force, outcome, len(comps), float(np.mean(run.moved)),
                         case.log.moved, peak_log, plateau_log, summary=summary)


def _failed(case: ReplayCase, message: str) -> RunLikelihood:
    nan = float("nan")
    return RunLikelihood(case.run_id, nan, nan, nan, 0, nan, case.log.moved, nan, nan, message)


def ensemble_loglik(
    case: ReplayCase,
    params: ReplayParams,
    k: int,
    *,
    seed: int = 0,
    priors: EnsemblePriors = NOMINAL_PRIORS,
    floor_n: float = LIKELIHOOD_FLOOR_N,
    summarise: bool = False,
) -> RunLikelihood:
    """The log-likelihood of ``case``'s logged peak, plateau and outcome under ``k`` twins drawn
    about ``params`` (see the module's docstring); NaN with a message when it cannot be replayed.
    ``summarise`` also keeps the ensemble's band and coverage (:class:`EnsembleSummary`)."""
    out = outcome_maker(case, 0.0)
    prep = prepare_twin(case, params, out)
    if isinstance(prep, ReplayOutcome):
        return _failed(case, prep.message)
    spec, _ = prep
    members = draw_members(spec, params, priors, k, member_rng(seed, case.run_id))
    try:
        run = run_members(case, spec, params, members)
    except SimError as err:
        return _failed(case, f"run {case.run_id}: {err}")
    if not run.comparisons:
        return _failed(case, run.problems[0][1] if run.problems else f"run {case.run_id}: no twin compared")
    return _score(case, run, params, k, seed, floor_n, summarise)


LikelihoodEvaluator = Callable[[Sequence[ReplayCase], Sequence[ReplayParams]], list[list[RunLikelihood]]]
"""For every parameter set, every case's :class:`RunLikelihood` (in order); the app's runs them
in worker processes."""


@dataclass(frozen=True)
class LikelihoodStep:
    """One parameter point: its values, the campaign's log-likelihood there, and the runs' parts."""

    values: dict[str, float]
    loglik: float
    runs: tuple[RunLikelihood, ...]


@dataclass(frozen=True)
class Posterior:
    """The calibrated parameters' posterior: per name its ``mean``, standard deviation ``sd``,
    95 % ``interval`` and ``mode`` (in the parameter's unit), ``sd_log`` (the sd of its log, for a
    log-scaled parameter; NaN otherwise); ``params``: the parameter set at the posterior mean;
    ``method``; every evaluated point in order; the runs used and those left out (id -> why)."""

    names: tuple[str, ...]
    mean: dict[str, float]
    sd: dict[str, float]
    sd_log: dict[str, float]
    interval: dict[str, tuple[float, float]]
    mode: dict[str, float]
    params: ReplayParams
    method: str
    k: int
    seed: int
    path: tuple[LikelihoodStep, ...]
    runs: tuple[str, ...]
    left_out: dict[str, str]

    def priors_after(self, priors: EnsemblePriors) -> EnsemblePriors:
        """``priors`` whose friction spread also carries the posterior's uncertainty of the campaign's
        friction (in quadrature), for ensembles drawn from the calibrated posterior."""
        import dataclasses

        s = self.sd_log.get("physics.mu_static", float("nan"))
        if not math.isfinite(s):
            return priors
        return dataclasses.replace(priors, mu_sigma=math.hypot(priors.mu_sigma, s))


def _sequential(k: int, seed: int, priors: EnsemblePriors, floor_n: float) -> LikelihoodEvaluator:
    def run(cases: Sequence[ReplayCase], sets: Sequence[ReplayParams]) -> list[list[RunLikelihood]]:
        return [[ensemble_loglik(c, p, k, seed=seed, priors=priors, floor_n=floor_n) for c in cases]
                for p in sets]

    return run


@dataclass(frozen=True)
class _Axis:
    name: str
    lo: float
    hi: float
    log: bool

    def to_t(self, v: float) -> float:
        return math.log(v) if self.log else v

    def from_t(self, t: float) -> float:
        return float(np.clip(math.exp(t) if self.log else t, self.lo, self.hi))

    @property
    def t_lo(self) -> float:
        return self.to_t(self.lo)

    @property
    def t_hi(self) -> float:
        return self.to_t(self.hi)


def calibrate_likelihood(
    cases: Sequence[ReplayCase],
    params: ReplayParams,
    names: Sequence[str],
    bounds: Mapping[str, tuple[float, float]] | None = None,
    *,
    k: int = 8,
    seed: int = 0,
    priors: EnsemblePriors = NOMINAL_PRIORS,
    floor_n: float = LIKELIHOOD_FLOOR_N,
    evaluate: LikelihoodEvaluator | None = None,
    coarse: int | None = None,
    resolution: float = 0.02,
    on_step: Callable[[LikelihoodStep], None] | None = None,
) -> Posterior:
    """The posterior of ``names`` (from :data:`~workbench.replay.params.CALIBRATABLE`) given the
    cases' logged pushes, each scored by ``k`` twins (see the module's docstring).

    ``coarse`` points per parameter span the bounds first (7 for one parameter, 5 for several);
    grids of half the spacing follow until the spacing is at most ``resolution`` (in log units for
    a log-scaled parameter: 0.02 is 2 %; else as a fraction of the bound width)."""
    if not cases:
        raise ConfigError("calibration needs at least one run")
    chosen = calibration_names(names)
    if not chosen:
        raise ConfigError(f"name at least one parameter to calibrate ({', '.join(CALIBRATABLE)})")
    if k < 2:
        raise ConfigError(f"an ensemble likelihood needs at least 2 twins per run; got {k}")
    axes = []
    for n in chosen:
        lo, hi = (bounds or {}).get(n, CALIBRATABLE[n])
        if not lo < hi:
            raise ConfigError(f"bounds of {n!r} must be increasing; got {lo}, {hi}")
        axes.append(_Axis(n, float(lo), float(hi), log=lo > 0))
    run = evaluate or _sequential(k, seed, priors, floor_n)
    done: dict[tuple[float, ...], LikelihoodStep] = {}

    def values_of(t: Sequence[float]) -> dict[str, float]:
        return {a.name: a.from_t(x) for a, x in zip(axes, t, strict=True)}

    def evaluate_points(points: Sequence[tuple[float, ...]]) -> None:
        fresh = [p for p in dict.fromkeys(tuple(round(x, 6) for x in p) for p in points) if p not in done]
        if not fresh:
            return
        sets = [params.with_values(values_of(p)) for p in fresh]
        for p, runs in zip(fresh, run(cases, sets), strict=True):
            step = LikelihoodStep(values_of(p), float("nan"), tuple(runs))
            done[p] = step
            if on_step is not None:
                on_step(_with_total(step))

    n_coarse = coarse or (7 if len(axes) == 1 else 5)
    if n_coarse < 3:
        raise ConfigError(f"the coarse grid needs at least 3 points per parameter; got {n_coarse}")
    spacing = [(a.t_hi - a.t_lo) / (n_coarse - 1) for a in axes]
    evaluate_points(list(itertools.product(*[np.linspace(a.t_lo, a.t_hi, n_coarse) for a in axes])))
    rounds: list[list[tuple[float, ...]]] = [list(done)]
    target = [resolution if a.log else resolution * (a.t_hi - a.t_lo) for a in axes]
    while any(s > t for s, t in zip(spacing, target, strict=True)):
        best = _best(done, cases)
        spacing = [s / 2 for s in spacing]
        grid = [[float(np.clip(c + j * s, a.t_lo, a.t_hi)) for j in (-2, -1, 0, 1, 2)]
                for c, s, a in zip(best, spacing, axes, strict=True)]
        points = list(itertools.product(*grid))
        evaluate_points(points)
        rounds.append(points)
    table, used, left_out = _loglik_table(done, cases)
    keys = list(table)
    total = np.array([table[p] for p in keys])
    path = tuple(_with_total(done[p], table[p]) for p in done)
    if len(axes) == 1:
        summary = _one_dimensional(axes[0], np.array([p[0] for p in keys]), total)
        method = "ensemble likelihood, posterior on a grid (PCHIP of the log posterior)"
    else:
        near = {tuple(round(x, 6) for x in p) for r in rounds[-2:] for p in r}
        pts = [p for p in keys if p in near]
        summary = _laplace(axes, np.array(pts), np.array([table[p] for p in pts]))
        method = "ensemble likelihood, Laplace approximation about the best grid point"
    mean = {a.name: summary[a.name][0] for a in axes}
    return Posterior(
        names=chosen,
        mean=mean,
        sd={a.name: summary[a.name][1] for a in axes},
        sd_log={a.name: summary[a.name][2] for a in axes},
        interval={a.name: (summary[a.name][3], summary[a.name][4]) for a in axes},
        mode={a.name: summary[a.name][5] for a in axes},
        params=params.with_values(mean),
        method=method,
        k=k,
        seed=seed,
        path=path,
        runs=tuple(used),
        left_out=left_out,
    )


def _with_total(step: LikelihoodStep, total: float | None = None) -> LikelihoodStep:
    if total is None:
        vals = [r.loglik for r in step.runs if math.isfinite(r.loglik)]
        total = float(np.sum(vals)) if vals else float("nan")
    return LikelihoodStep(step.values, total, step.runs)


def _loglik_table(done: Mapping[tuple[float, ...], LikelihoodStep], cases: Sequence[ReplayCase]
                  ) -> tuple[dict[tuple[float, ...], float], list[str], dict[str, str]]:
    """The campaign's log-likelihood at each point: runs that replay nowhere are left out, a run's
    failure at a point counts as its lowest log-likelihood anywhere."""
    ll = np.array([[r.loglik for r in step.runs] for step in done.values()], dtype=np.float64)
    finite = np.isfinite(ll)
    use = np.asarray(finite.any(axis=0), dtype=bool)
    left_out = {}
    for j, case in enumerate(cases):
        if not use[j]:
            first = next(iter(done.values())).runs[j]
            left_out[case.run_id] = first.message or "could not be replayed"
    if not use.any():
        raise ReplayError("no run could be replayed at any parameter value; " +
                          "; ".join(f"{r}: {m}" for r, m in list(left_out.items())[:3]))
    worst = np.where(finite, ll, np.inf).min(axis=0)
    filled = np.where(finite, ll, worst[None, :])[:, use]
    totals = filled.sum(axis=1)
    used = [c.run_id for c, u in zip(cases, use, strict=True) if u]
    return {p: float(t) for p, t in zip(done, totals, strict=True)}, used, left_out


def _best(done: Mapping[tuple[float, ...], LikelihoodStep], cases: Sequence[ReplayCase]) -> tuple[float, ...]:
    table, _, _ = _loglik_table(done, cases)
    return max(table, key=lambda p: (table[p], -sum(abs(x) for x in p)))


def _one_dimensional(axis: _Axis, t: FloatArray, lp: FloatArray) -> dict[str, tuple[float, ...]]:
    from scipy.interpolate import PchipInterpolator

    order = np.argsort(t)
    t, lp = t[order], lp[order]
    fine = np.linspace(axis.t_lo, axis.t_hi, 20001)
    curve = PchipInterpolator(t, lp, extrapolate=True)(fine) if t.size >= 2 else np.zeros_like(fine)
    w = np.exp(curve - curve.max())
    w /= w.sum()
    theta = np.array([axis.from_t(x) for x in fine]) if axis.log else fine
    mean = float(w @ theta)
    sd = float(math.sqrt(max(w @ (theta - mean) ** 2, 0.0)))
    cdf = np.cumsum(w)
    lo = float(theta[min(int(np.searchsorted(cdf, 0.025)), theta.size - 1)])
    hi = float(theta[min(int(np.searchsorted(cdf, 0.975)), theta.size - 1)])
    mode = float(theta[int(np.argmax(curve))])
    if axis.log:
        mt = float(w @ fine)
        sd_log = float(math.sqrt(max(w @ (fine - mt) ** 2, 0.0)))
    else:
        sd_log = float("nan")
    return {axis.name: (mean, sd, sd_log, lo, hi, mode)}


def _laplace(axes: Sequence[_Axis], pts: FloatArray, lp: FloatArray) -> dict[str, tuple[float, ...]]:
    """Mean and covariance (in the axes' t units) from a least-squares quadratic of the log posterior."""
    d = len(axes)
    i_best = int(np.argmax(lp))
    centre = pts[i_best]
    x = pts - centre
    cols = [np.ones(len(x))] + [x[:, i] for i in range(d)]
    pairs = [(i, j) for i in range(d) for j in range(i, d)]
    cols += [x[:, i] * x[:, j] for i, j in pairs]
    coef, *_ = np.linalg.lstsq(np.column_stack(cols), lp, rcond=None)
    h = np.zeros((d, d))
    for (i, j), c in zip(pairs, coef[1 + d:], strict=True):
        if i == j:
            h[i, i] = 2 * c
        else:
            h[i, j] = h[j, i] = c
    g = coef[1:1 + d]
    try:
        cov = np.linalg.inv(-h)
        ok = bool(np.all(np.linalg.eigvalsh(-h) > 0))
    except np.linalg.LinAlgError:
        ok = False
    if not ok:
        raise ReplayError("the log posterior is not peaked over the grid (the parameters are not identified "
                          "by these runs); calibrate one of them")
    mu_t = centre + cov @ g
    out: dict[str, tuple[float, ...]] = {}
    for i, a in enumerate(axes):
        s = float(math.sqrt(cov[i, i]))
        lo, hi = mu_t[i] - 1.959964 * s, mu_t[i] + 1.959964 * s
        if a.log:
            mean = float(math.exp(mu_t[i] + 0.5 * s * s))
            sd = float(mean * math.sqrt(math.expm1(s * s)))
            out[a.name] = (mean, sd, s, a.from_t(lo), a.from_t(hi), a.from_t(float(mu_t[i])))
        else:
            mode = a.from_t(float(mu_t[i]))
            out[a.name] = (float(mu_t[i]), s, float("nan"), a.from_t(lo), a.from_t(hi), mode)
    return out
