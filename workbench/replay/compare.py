"""Comparing a logged force trace with the twin's: tare, onset, lag, RMSE, peak, plateau.

Both signals are tared on the same pre-contact window (the median over ``tare_s`` from the window's
start). The onset of each is its first sample of 10 ms above ``max(onset_min_n, onset_k_sigma * sigma)``
(sigma: the logged noise in the tare window). The twin's trace is shifted so the onsets coincide,
then the shift is refined by a grid search (the twin's step, within ``+-lag_max_s``) minimising the
push-axis RMSE. Metrics are computed at the logged samples: RMSE raw and after a centred moving
average of ``smooth_s`` (50 ms), both normalised by the logged peak (of the smoothed trace), peak
error and plateau error (twin minus log; the plateau is the median of the smoothed force from
0.1 s after the peak to where it falls below half the peak), and the lag (log clock minus twin
clock).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from workbench.core import ReplayError
from workbench.replay.params import ReplayParams

__all__ = ["ForceComparison", "compare_forces", "moving_average", "plateau_force", "tare_onset"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

_PLATEAU_SKIP_S = 0.1
_HOLD_S = 0.01


@dataclass(frozen=True)
class ForceComparison:
    """Metrics (N, s) and the aligned traces at the logged samples in the compared window.

    ``stamp_ns`` (k,), ``f_log_n`` / ``f_sim_n`` (k,): tared push-axis force; ``fn_log_n`` /
    ``fn_sim_n``: tared normal component.
    """

    rmse_n: float
    rmse_50ms_n: float
    nrmse: float
    nrmse_50ms: float
    peak_log_n: float
    peak_sim_n: float
    peak_error_n: float
    plateau_log_n: float
    plateau_sim_n: float
    plateau_error_n: float
    rmse_normal_n: float
    lag_s: float
    onset_log_ns: int | None
    onset_sim_ns: int | None
    stamp_ns: IntArray
    f_log_n: FloatArray
    f_sim_n: FloatArray
    fn_log_n: FloatArray
    fn_sim_n: FloatArray


def moving_average(values: npt.ArrayLike, window: int) -> FloatArray:
    """Centred moving average over ``window`` samples (shrinking at the ends)."""
    v = np.asarray(values, dtype=np.float64)
    if window <= 1 or v.size == 0:
        return v.copy()
    kernel = np.ones(window)
    num = np.convolve(v, kernel, mode="same")
    den = np.convolve(np.ones(v.size), kernel, mode="same")
    return np.asarray(num / den, dtype=np.float64)


def tare_onset(
    t_ns: IntArray, f: FloatArray, start_ns: int, params: ReplayParams, sigma: float | None = None
) -> tuple[FloatArray, float, int | None]:
    """Tare ``f`` (n, d) on ``[start_ns, start_ns + tare_s]``; return (tared, noise sigma of the first
    column there, onset time of the first column or None)."""
    win = (t_ns >= start_ns) & (t_ns <= start_ns + round(params.tare_s * 1e9))
    if np.count_nonzero(win) < 3:
        raise ReplayError(
            f"the tare window of {params.tare_s} s holds {np.count_nonzero(win)} samples; "
            "the trace must start before contact"
        )
    tared = f - np.median(f[win], axis=0)
    noise = float(np.std(tared[win, 0])) if sigma is None else sigma
    level = max(params.onset_min_n, params.onset_k_sigma * noise)
    mask = (t_ns > start_ns + round(params.tare_s * 1e9)) & (tared[:, 0] > level)
    # Contact holds: the first sample that starts ``_HOLD_S`` above the level (not a noise spike).
    rate = 1e9 / float(np.median(np.diff(t_ns))) if t_ns.size > 1 else 500.0
    k = max(1, round(_HOLD_S * rate))
    held = np.convolve(mask.astype(np.int64), np.ones(k, dtype=np.int64), mode="full")[k - 1 :] == k
    above = np.flatnonzero(held)
    return tared, noise, (int(t_ns[above[0]]) if above.size else None)


def plateau_force(f_smooth: FloatArray, t_s: FloatArray) -> float:
    """Median of a smoothed push force from 0.1 s after its peak to where it drops below half the peak
    (the peak when that span is empty)."""
    if f_smooth.size == 0:
        return float("nan")
    k = int(np.argmax(f_smooth))
    peak = float(f_smooth[k])
    below = np.flatnonzero(f_smooth[k:] < 0.5 * peak)
    end = k + int(below[0]) if below.size else f_smooth.size
    span = (t_s >= t_s[k] + _PLATEAU_SKIP_S) & (np.arange(f_smooth.size) < end)
    return float(np.median(f_smooth[span])) if np.any(span) else peak


def compare_forces(
    log_ns: npt.ArrayLike,
    log_force_n: npt.ArrayLike,
    sim_ns: npt.ArrayLike,
    sim_force_n: npt.ArrayLike,
    start_ns: int,
    params: ReplayParams,
    start_sim_ns: int | None = None,
) -> ForceComparison:
    """Compare the logged force (``log_ns`` (n,), ``log_force_n`` (n, 2): push axis, normal) with the
    twin's (``sim_ns`` (m,), ``sim_force_n`` (m, 2)), both tared from ``start_ns`` (the twin's tare
    window starts at ``start_sim_ns``, default ``start_ns``). Logged samples after the twin's trace
    ends are not compared."""
    lt = np.asarray(log_ns, dtype=np.int64)
    lf = np.asarray(log_force_n, dtype=np.float64)
    st = np.asarray(sim_ns, dtype=np.int64)
    sf = np.asarray(sim_force_n, dtype=np.float64)
    s_start = start_ns if start_sim_ns is None else start_sim_ns
    log_t, sigma, on_log = tare_onset(lt, lf, start_ns, params)
    sim_t, _, on_sim = tare_onset(st, sf, s_start, params, sigma=sigma)
    base_lag = (on_log - on_sim) if (on_log is not None and on_sim is not None) else start_ns - s_start
    step = max(1, int(np.median(np.diff(st)))) if st.size > 1 else round(params.physics.timestep_s * 1e9)
    n_grid = round(params.lag_max_s * 1e9 / step)
    keep = (
        (lt >= start_ns)
        & (lt <= st[-1] + base_lag - n_grid * step)
        & (lt >= st[0] + base_lag + n_grid * step)
    )
    if np.count_nonzero(keep) < 10:
        raise ReplayError("the twin's trace and the log overlap in fewer than 10 samples")
    t = lt[keep]
    fl = log_t[keep]
    xs = (st - st[0]).astype(np.float64)

    def sim_at(lag: int) -> FloatArray:
        q = (t - lag - st[0]).astype(np.float64)
        return np.column_stack([np.interp(q, xs, sim_t[:, k]) for k in range(sim_t.shape[1])])

    best_lag, best = base_lag, np.inf
    for j in range(-n_grid, n_grid + 1):
        lag = base_lag + j * step
        err = float(np.mean((sim_at(lag)[:, 0] - fl[:, 0]) ** 2))
        if err < best - 1e-12:
            best, best_lag = err, lag
    fs = sim_at(best_lag)
    rate = 1e9 / float(np.median(np.diff(t))) if t.size > 1 else 500.0
    window = max(1, round(params.smooth_s * rate))
    ls, ss = moving_average(fl[:, 0], window), moving_average(fs[:, 0], window)
    t_s = (t - t[0]) / 1e9
    peak_log, peak_sim = float(ls.max()), float(ss.max())
    scale = max(peak_log, params.onset_min_n)
    rmse = float(np.sqrt(np.mean((fs[:, 0] - fl[:, 0]) ** 2)))
    rmse50 = float(np.sqrt(np.mean((ss - ls) ** 2)))
    plat_log, plat_sim = plateau_force(ls, t_s), plateau_force(ss, t_s)
    return ForceComparison(
        rmse_n=rmse,
        rmse_50ms_n=rmse50,
        nrmse=rmse / scale,
        nrmse_50ms=rmse50 / scale,
        peak_log_n=peak_log,
        peak_sim_n=peak_sim,
        peak_error_n=peak_sim - peak_log,
        plateau_log_n=plat_log,
        plateau_sim_n=plat_sim,
        plateau_error_n=plat_sim - plat_log,
        rmse_normal_n=float(np.sqrt(np.mean((fs[:, 1] - fl[:, 1]) ** 2))),
        lag_s=best_lag / 1e9,
        onset_log_ns=on_log,
        onset_sim_ns=on_sim,
        stamp_ns=t,
        f_log_n=fl[:, 0],
        f_sim_n=fs[:, 0],
        fn_log_n=fl[:, 1],
        fn_sim_n=fs[:, 1],
    )
