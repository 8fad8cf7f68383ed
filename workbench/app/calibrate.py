"""``workbench replay --calibrate``: the posterior of the twin's friction by ensemble likelihood.

The use case around :func:`~workbench.replay.calibrate_likelihood`: gather the fit runs' and the
held-out runs' cases from the store, score every (parameter point, run) pair in worker processes,
write the calibrated parameter file (the posterior mean, and an ``[replay.ensemble]`` table whose
friction spread carries the posterior's uncertainty, so ``replay --ensemble --params FILE`` draws
from the calibrated posterior), and score the held-out runs under the nominal and the calibrated
ensemble: their log-likelihood, whether ``p_moved`` is on the right side of 0.5, and the band's
coverage of their logged force.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.app.faults import SkippedRun, skipped_from
from workbench.app.perception import PerceptionConfig
from workbench.core import ReplayError
from workbench.core.progress import task
from workbench.replay import (
    LIKELIHOOD_FLOOR_N,
    NOMINAL_PRIORS,
    EnsemblePriors,
    LikelihoodStep,
    Posterior,
    ReplayCase,
    ReplayParams,
    RunLikelihood,
    calibrate_likelihood,
    ensemble_loglik,
    write_params,
)
from workbench.store import Store

__all__ = ["HeldOutScore", "LikelihoodCalibration", "calibrate_by_likelihood", "held_out_score"]


@dataclass(frozen=True)
class HeldOutScore:
    """Held-out runs under one ensemble: mean log-likelihood per run, how many have ``p_moved`` on
    the side of 0.5 their logged outcome is on (of those with a known outcome), and the median band
    coverage of the moved ones (NaN when none moved or none could be summarised)."""

    n: int
    mean_loglik: float
    right_side: int
    n_known: int
    median_coverage_moved: float
    runs: tuple[RunLikelihood, ...]


def held_out_score(runs: Sequence[RunLikelihood]) -> HeldOutScore:
    """The :class:`HeldOutScore` of the runs' likelihoods (those that replayed)."""
    ok = [r for r in runs if math.isfinite(r.loglik)]
    known = [r for r in ok if r.moved_log is not None and r.p_moved != 0.5]
    right = sum((r.p_moved > 0.5) == bool(r.moved_log) for r in known)
    cov = [r.summary.band_coverage for r in ok if r.moved_log and r.summary is not None]
    return HeldOutScore(
        n=len(ok),
        mean_loglik=float(np.mean([r.loglik for r in ok])) if ok else float("nan"),
        right_side=right,
        n_known=len(known),
        median_coverage_moved=float(np.median(cov)) if cov else float("nan"),
        runs=tuple(runs),
    )


@dataclass(frozen=True)
class LikelihoodCalibration:
    """A calibration by ensemble likelihood: the posterior, the file written (and the priors in it),
    the fit and held-out runs, the held-out runs scored under the nominal and the calibrated
    ensemble, and the runs left out."""

    posterior: Posterior
    params_path: Path
    priors: EnsemblePriors
    fit_runs: tuple[str, ...]
    held_out_runs: tuple[str, ...]
    held_out_nominal: HeldOutScore | None
    held_out_calibrated: HeldOutScore | None
    held_out_source: str
    skipped: tuple[SkippedRun, ...] = ()


def _loglik_task(pair: tuple[ReplayCase, ReplayParams], k: int, seed: int, priors: EnsemblePriors,
                 floor_n: float, summarise: bool) -> RunLikelihood:
    case, params = pair
    return ensemble_loglik(case, params, k, seed=seed, priors=priors, floor_n=floor_n, summarise=summarise)


class _Scorer:
    """Scores (case, parameter set) pairs, in a spawn pool when there is one; advances the
    progress listener by one item per pair."""

    def __init__(self, pool: object | None, k: int, seed: int, priors: EnsemblePriors, floor_n: float,
                 advance: Callable[[str], None]) -> None:
        self.pool, self.k, self.seed, self.priors, self.floor_n = pool, k, seed, priors, floor_n
        self.advance = advance

    def score(self, pairs: Sequence[tuple[ReplayCase, ReplayParams]], priors: EnsemblePriors | None = None,
              summarise: bool = False) -> list[RunLikelihood]:
        work = functools.partial(_loglik_task, k=self.k, seed=self.seed, priors=priors or self.priors,
                                 floor_n=self.floor_n, summarise=summarise)
        results = map(work, pairs) if self.pool is None else self.pool.map(work, pairs)  # type: ignore[attr-defined]
        out = []
        for r in results:
            out.append(r)
            self.advance(r.run_id)
        return out

    def __call__(self, cases: Sequence[ReplayCase],
                 sets: Sequence[ReplayParams]) -> list[list[RunLikelihood]]:
        flat = self.score([(c, p) for p in sets for c in cases])
        n = len(cases)
        return [flat[i * n:(i + 1) * n] for i in range(len(sets))]


def calibrate_by_likelihood(
    store_root: Path,
    run_ids: Sequence[str],
    params: ReplayParams,
    names: Sequence[str],
    out_path: Path,
    *,
    held_out: Sequence[str] = (),
    truth: bool = False,
    held_out_truth: bool | None = None,
    jobs: int = 1,
    k: int = 8,
    seed: int = 0,
    priors: EnsemblePriors = NOMINAL_PRIORS,
    perception: PerceptionConfig | None = None,
    resolution: float = 0.02,
    on_step: Callable[[LikelihoodStep], None] | None = None,
) -> LikelihoodCalibration:
    """Fit ``names`` to ``run_ids`` by ensemble likelihood (``k`` twins per run and point, drawn with
    ``seed`` from ``priors``), write the parameter file to ``out_path`` and score ``held_out``.
    Runs are named as :func:`~workbench.app.replay.replay_runs` says; a run whose case cannot be
    gathered, or that replays at no parameter value, is left out (``skipped`` says why)."""
    from workbench.app.replay import _cases, _pool

    perc = perception or PerceptionConfig()
    store = Store.open(store_root)
    fit_ids = store.resolve_runs(run_ids) if run_ids else store.run_ids()
    held_ids = store.resolve_runs(held_out)
    fit_ids = [r for r in fit_ids if r not in set(held_ids)]
    problems: dict[str, str] = {}
    fit_cases = _cases(store, fit_ids, truth, perc, problems)
    if not fit_cases:
        why = "; ".join(f"{r}: {m}" for r, m in problems.items()) or "no run given"
        raise ReplayError(f"no run to calibrate on ({why})")
    held_from_truth = truth if held_out_truth is None else held_out_truth
    held_cases = _cases(store, held_ids, held_from_truth, perc, problems)
    pool = _pool(jobs) if jobs > 1 else None
    try:
        with task("calibrate", None) as advance:
            scorer = _Scorer(pool, k, seed, priors, LIKELIHOOD_FLOOR_N, advance)
            post = calibrate_likelihood(fit_cases, params, names, k=k, seed=seed, priors=priors,
                                        evaluate=scorer, resolution=resolution, on_step=on_step)
            calibrated_priors = post.priors_after(priors)
            nominal_score = calibrated_score = None
            if held_cases:
                nominal_score = held_out_score(scorer.score([(c, params) for c in held_cases], priors,
                                                            summarise=True))
                calibrated_score = held_out_score(scorer.score([(c, post.params) for c in held_cases],
                                                               calibrated_priors, summarise=True))
    finally:
        if pool is not None:
            pool.shutdown()
    problems.update(post.left_out)
    path = write_params(post.params, out_path, comment=_comment(post, truth), priors=calibrated_priors)
    return LikelihoodCalibration(
        posterior=post,
        params_path=path,
        priors=calibrated_priors,
        fit_runs=post.runs,
        held_out_runs=tuple(c.run_id for c in held_cases),
        held_out_nominal=nominal_score,
        held_out_calibrated=calibrated_score,
        held_out_source="truth" if held_from_truth else "cloud",
        skipped=skipped_from("calibrate", problems),
    )


def _comment(post: Posterior, truth: bool) -> str:
    lines = [f"calibrated by workbench replay --calibrate (ensemble likelihood, {post.k} twins per run) on "
             f"{len(post.runs)} runs ({'truth' if truth else 'cloud'} twins), {len(post.path)} points"]
    for n in post.names:
        lo, hi = post.interval[n]
        lines.append(f"{n}: posterior mean {post.mean[n]:.4g}, sd {post.sd[n]:.3g}, 95 % interval "
                     f"[{lo:.4g}, {hi:.4g}], mode {post.mode[n]:.4g}")
    return "\n".join(lines)
