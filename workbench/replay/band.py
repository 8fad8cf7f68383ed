"""Distribution-level agreement of an ensemble of twins with one log: band, coverage, CRPS.

An ensemble replay compares each twin with the log as a single replay does
(:func:`~workbench.replay.compare.compare_forces`: tare, onset, lag); this module turns the K
comparisons into the ensemble's verdict:

- the band: at each logged F/T sample the twins share, the 5, 50 and 95 % quantiles of the twins'
  tared push-axis force after the 50 ms moving average (``smooth_s``). The twins predict the
  *measured* force, so the band's half-widths are combined in quadrature with the logged sensor
  noise (1.645 sigma of the 50 ms-averaged log in the tare window): a log that is a true member of
  the ensemble, noise included, lies inside it about 90 % of the time, and a held push's collapsed
  ensemble is not scored against the sensor's noise alone;
- ``band_coverage``: the fraction of the logged (50 ms-averaged) samples inside the band, and
  ``band_width_n`` its mean width;
- ``peak_crps_n`` / ``plateau_crps_n``: the continuous ranked probability score of the logged peak
  and plateau against the twins' (the empirical distribution of the K values:
  CRPS = E|X - y| - 0.5 E|X - X'|, both expectations over all members and pairs; 0 for an ensemble
  collapsed on the log, in N);
- the median member: the medoid of the majority outcome's twins (the one closest to their pointwise
  median force, :func:`medoid_member`), a real trajectory whose single-twin metrics stand for the
  ensemble's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from workbench.core import ReplayError
from workbench.replay.compare import ForceComparison, moving_average
from workbench.replay.params import ReplayParams

__all__ = ["BAND_QUANTILES", "EnsembleSummary", "crps", "ensemble_summary", "median_member", "medoid_member"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

BAND_QUANTILES = (0.05, 0.5, 0.95)
"""The band's lower edge, centre and upper edge (quantiles of the twins' force)."""

_Z90 = 1.6448536269514722  # the standard normal's 95 % quantile: a central 90 % noise interval


@dataclass(frozen=True)
class EnsembleSummary:
    """An ensemble replay's distribution-level metrics and band.

    ``k``: twins compared (of ``k_drawn`` drawn; a twin that did not settle or could not be compared
    is left out); ``seed``: the draw's seed; ``band_coverage`` in [0, 1], ``band_width_n``,
    ``p_moved`` (fraction of compared twins whose rock moved), ``peak_crps_n``, ``plateau_crps_n``
    (>= 0); ``median_member``: index (in draw order) of the member whose metrics the outcome's single-
    twin keys are; ``noise_n``: the 50 ms-averaged logged noise the band includes; the band at
    ``stamp_ns`` (n,): ``q05_n``, ``q50_n``, ``q95_n`` (n,) with the noise, ``f_log_n`` the 50 ms
    averaged log there."""

    k: int
    k_drawn: int
    seed: int
    band_coverage: float
    band_width_n: float
    p_moved: float
    peak_crps_n: float
    plateau_crps_n: float
    median_member: int
    noise_n: float
    stamp_ns: IntArray
    q05_n: FloatArray
    q50_n: FloatArray
    q95_n: FloatArray
    f_log_n: FloatArray


def crps(samples: npt.ArrayLike, observed: float) -> float:
    """CRPS (in the samples' unit) of ``observed`` against the empirical distribution of ``samples``
    (k,): ``mean|x_i - y| - 0.5 mean_ij |x_i - x_j|`` (i, j over all pairs, i = j included: the
    exact CRPS of the step CDF). NaN when there are no finite samples or the observation is not."""
    x = np.asarray(samples, dtype=np.float64).ravel()
    x = x[np.isfinite(x)]
    if x.size == 0 or not np.isfinite(observed):
        return float("nan")
    spread = float(np.abs(x[:, None] - x[None, :]).mean())
    return float(np.abs(x - observed).mean() - 0.5 * spread)


def median_member(comparisons: Sequence[ForceComparison], moved: Sequence[bool] | None = None) -> int:
    """Index of the comparison whose ``nrmse_50ms`` is the median (the lower of the two middle ones
    for an even count; ties by index).

    With ``moved`` (each twin's outcome) the median is taken among the twins of the ensemble's
    majority outcome (all of them on a tie), so the single-twin keys describe a typical member of
    what the ensemble says happens: a held rock's few twins that creep under a lower friction draw
    do not set them (on the 90-run demo they made one held push miss 3 %)."""
    if not comparisons:
        raise ReplayError("an ensemble needs at least one compared twin")
    members = list(range(len(comparisons)))
    if moved is not None and len(moved) == len(comparisons):
        n_moved = sum(bool(m) for m in moved)
        if 2 * n_moved != len(moved):
            majority = 2 * n_moved > len(moved)
            members = [i for i in members if bool(moved[i]) == majority]
    order = sorted(members, key=lambda i: (comparisons[i].nrmse_50ms, i))
    return order[(len(order) - 1) // 2]


def medoid_member(traces: npt.ArrayLike, moved: Sequence[bool] | None = None) -> int:
    """Index of the member whose force trace (row of ``traces`` (k, n), at shared samples) is closest
    (RMS) to the pointwise median of the traces of the ensemble's majority outcome (all members on a
    tie or without outcomes); ties by index. The typical twin of what the ensemble says happens,
    chosen without looking at the log (:func:`median_member` ranks the twins by their error against
    it): on the 90-run demo's one held push that missed 3 % with the median error's twin (3.44 %,
    p_moved 0.19) the medoid replays it within 2.88 %."""
    x = np.atleast_2d(np.asarray(traces, dtype=np.float64))
    members = list(range(x.shape[0]))
    if not members:
        raise ReplayError("an ensemble needs at least one compared twin")
    if moved is not None and len(moved) == len(members):
        n_moved = sum(bool(m) for m in moved)
        if 2 * n_moved != len(moved):
            majority = 2 * n_moved > len(moved)
            members = [i for i in members if bool(moved[i]) == majority]
    centre = np.median(x[members], axis=0)
    return min(members, key=lambda i: (float(np.sqrt(np.mean((x[i] - centre) ** 2))), i))


def _window(comp: ForceComparison, params: ReplayParams) -> int:
    t = comp.stamp_ns
    rate = 1e9 / float(np.median(np.diff(t))) if t.size > 1 else 500.0
    return max(1, round(params.smooth_s * rate))


def ensemble_summary(
    comparisons: Sequence[ForceComparison],
    moved: Sequence[bool],
    params: ReplayParams,
    *,
    k_drawn: int,
    seed: int,
    indices: Sequence[int] | None = None,
) -> EnsembleSummary:
    """The ensemble's metrics from its members' comparisons with the log (one per compared twin, in
    draw order) and whether each twin's rock moved. ``indices``: the members' draw indices (default
    0..k-1). Raises :class:`ReplayError` when the twins share fewer than 10 logged samples."""
    if not comparisons:
        raise ReplayError("an ensemble needs at least one compared twin")
    idx = list(range(len(comparisons))) if indices is None else list(indices)
    first = comparisons[0]
    window = _window(first, params)
    lo_ns = max(int(c.stamp_ns[0]) for c in comparisons)
    hi_ns = min(int(c.stamp_ns[-1]) for c in comparisons)
    stamps = first.stamp_ns[(first.stamp_ns >= lo_ns) & (first.stamp_ns <= hi_ns)]
    traces = []
    for c in comparisons:
        smooth = moving_average(c.f_sim_n, window)
        pos = np.searchsorted(c.stamp_ns, stamps)
        pos = np.clip(pos, 0, c.stamp_ns.size - 1)
        if not np.array_equal(c.stamp_ns[pos], stamps):
            raise ReplayError("the ensemble's twins were compared at different logged samples")
        traces.append(smooth[pos])
    if stamps.size < 10:
        raise ReplayError("the ensemble's twins share fewer than 10 compared samples")
    x = np.vstack(traces)
    med = medoid_member(x, moved)
    ref = comparisons[med]
    ref_pos = np.searchsorted(ref.stamp_ns, stamps)
    log_s = moving_average(ref.f_log_n, window)
    log_at = log_s[ref_pos]
    tare = ref.stamp_ns <= ref.stamp_ns[0] + round(params.tare_s * 1e9)
    noise = float(np.std(log_s[tare])) if np.count_nonzero(tare) >= 3 else 0.0
    q05, q50, q95 = np.quantile(x, BAND_QUANTILES, axis=0)
    half = _Z90 * noise
    lower = q50 - np.hypot(q50 - q05, half)
    upper = q50 + np.hypot(q95 - q50, half)
    inside = (log_at >= lower) & (log_at <= upper)
    return EnsembleSummary(
        k=len(comparisons),
        k_drawn=k_drawn,
        seed=seed,
        band_coverage=float(np.mean(inside)),
        band_width_n=float(np.mean(upper - lower)),
        p_moved=float(np.mean(np.asarray(moved, dtype=bool))),
        peak_crps_n=crps([c.peak_sim_n for c in comparisons], ref.peak_log_n),
        plateau_crps_n=crps([c.plateau_sim_n for c in comparisons], ref.plateau_log_n),
        median_member=idx[med],
        noise_n=noise,
        stamp_ns=np.asarray(stamps, dtype=np.int64),
        q05_n=np.asarray(lower, dtype=np.float64),
        q50_n=np.asarray(q50, dtype=np.float64),
        q95_n=np.asarray(upper, dtype=np.float64),
        f_log_n=np.asarray(log_at, dtype=np.float64),
    )
