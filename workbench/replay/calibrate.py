"""Calibration: fit chosen twin parameters to logged pushes by bounded minimisation.

The objective is the mean normalised RMSE on the 50 ms average (``nrmse_50ms``) over the given
cases; a case that fails to replay counts as ``failure_penalty``. One parameter is fitted with
``scipy.optimize.minimize_scalar`` (bounded Brent), several with ``scipy.optimize.minimize``
(Powell, bounded). Every evaluation is recorded (parameter values and objective), so the path can
be reported; the result is a new :class:`~workbench.replay.params.ReplayParams`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from workbench.core import ConfigError
from workbench.replay.params import CALIBRATABLE, ReplayParams, calibration_names
from workbench.replay.session import ReplayCase, ReplayOutcome, replay_case

__all__ = ["CalibrationResult", "CalibrationStep", "Evaluator", "calibrate", "mean_error"]

Evaluator = Callable[[Sequence[ReplayCase], ReplayParams], list[ReplayOutcome]]
"""Replays cases with parameters (in order); the default runs them one after another."""


@dataclass(frozen=True)
class CalibrationStep:
    """One evaluation of the objective: the parameter values and the mean normalised RMSE."""

    values: dict[str, float]
    objective: float


@dataclass(frozen=True)
class CalibrationResult:
    """The fitted parameters, the objective before and after, and every evaluation in order."""

    params: ReplayParams
    names: tuple[str, ...]
    initial_objective: float
    objective: float
    path: tuple[CalibrationStep, ...]
    method: str
    success: bool


def _sequential(cases: Sequence[ReplayCase], params: ReplayParams) -> list[ReplayOutcome]:
    return [replay_case(c, params) for c in cases]


def mean_error(outcomes: Sequence[ReplayOutcome], failure_penalty: float = 1.0) -> float:
    """Mean ``nrmse_50ms`` over outcomes (``failure_penalty`` for each that did not replay)."""
    if not outcomes:
        return float("nan")
    vals = [o.comparison.nrmse_50ms if o.comparison is not None else failure_penalty for o in outcomes]
    return float(np.mean(vals))


def calibrate(
    cases: Sequence[ReplayCase],
    params: ReplayParams,
    names: Sequence[str],
    bounds: Mapping[str, tuple[float, float]] | None = None,
    *,
    evaluate: Evaluator | None = None,
    xtol: float = 1e-3,
    max_evaluations: int = 60,
    failure_penalty: float = 1.0,
    on_step: Callable[[CalibrationStep], None] | None = None,
) -> CalibrationResult:
    """Fit ``names`` (from :data:`~workbench.replay.params.CALIBRATABLE`, e.g. ``physics.mu_static``)
    to ``cases``.

    ``bounds`` overrides the default bounds per name; ``xtol`` is the tolerance on the parameters
    (relative to each one's bound width for Powell); at most ``max_evaluations`` objective calls.
    """
    if not cases:
        raise ConfigError("calibration needs at least one run")
    chosen = calibration_names(names)
    if not chosen:
        raise ConfigError(f"name at least one parameter to calibrate ({', '.join(CALIBRATABLE)})")
    box = {n: (bounds or {}).get(n, CALIBRATABLE[n]) for n in chosen}
    run = evaluate or _sequential
    path: list[CalibrationStep] = []
    cache: dict[tuple[float, ...], float] = {}

    def objective(x: np.ndarray) -> float:
        vals = {n: float(np.clip(v, *box[n])) for n, v in zip(chosen, np.atleast_1d(x), strict=True)}
        key = tuple(round(v, 12) for v in vals.values())
        if key in cache:
            return cache[key]
        value = mean_error(run(cases, params.with_values(vals)), failure_penalty)
        cache[key] = value
        step = CalibrationStep(vals, value)
        path.append(step)
        if on_step is not None:
            on_step(step)
        return value

    x0 = np.array([params.value(n) for n in chosen])
    initial = objective(x0)
    if len(chosen) == 1:
        lo, hi = box[chosen[0]]
        res = optimize.minimize_scalar(
            lambda v: objective(np.array([v])),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": xtol, "maxiter": max_evaluations},
        )
        best_x, success, method = np.array([float(res.x)]), bool(res.success), "minimize_scalar(bounded)"
    else:
        widths = np.array([box[n][1] - box[n][0] for n in chosen])
        res = optimize.minimize(
            lambda v: objective(v * widths),
            x0 / widths,
            method="Powell",
            bounds=[(box[n][0] / w, box[n][1] / w) for n, w in zip(chosen, widths, strict=True)],
            options={"xtol": xtol, "maxfev": max_evaluations},
        )
        best_x, success, method = np.asarray(res.x) * widths, bool(res.success), "minimize(Powell, bounded)"
    best = min(path, key=lambda s: s.objective)
    if objective(best_x) > best.objective:
        best_x = np.array([best.values[n] for n in chosen])
    values = {n: float(np.clip(v, *box[n])) for n, v in zip(chosen, best_x, strict=True)}
    return CalibrationResult(
        params=params.with_values(values),
        names=chosen,
        initial_objective=initial,
        objective=min(s.objective for s in path),
        path=tuple(path),
        method=method,
        success=success,
    )
