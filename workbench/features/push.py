"""Push events from a force-torque stream: tare, onset, peak force, plateau, outcome guess.

:func:`detect_pushes` takes the samples of one wrench topic (time stamps in ns and forces in N) and
returns every push it finds, with the run's health notes. The steps:

1. **Tare** on a pre-contact window: the per-axis median of the first ``tare_s`` seconds (real
   sensors read a bias of a few tenths of a newton plus the tool's weight). The noise ``noise_n``
   is the RMS of the tared, filtered force magnitude over that window.
2. **Filter** (optional): a centred moving average of ``smooth_s`` over each axis (0 turns it off).
   The filtered peak is the event's ``f_max_n``; the raw peak is kept as ``f_max_raw_n``. With white
   noise of sigma per axis the raw maximum over a long plateau overshoots by about 3 sigma; the
   filter lowers a sharp breakaway peak instead. On four simulated pushes (500 Hz, 0.15 N noise)
   the 20 ms filtered peak is within 1.5 % of the noise-free force on average, the raw one 0.5 to 11 %
   above it (tests/features/test_push.py).
3. **Contact**: samples whose tared filtered magnitude exceeds ``max(min_force_n, k_sigma *
   noise_n)``. Runs of such samples closer than ``merge_gap_s`` are one push (the ringing after a
   release is not a new push); pushes shorter than ``min_duration_s`` are dropped.
4. Per push, with ``tare="local"``, the sensor is tared again on the quiet ``tare_s`` before the
   push (after an earlier push the sensor may read a small offset). A change of the reading
   outside contact larger than the threshold (a re-oriented tool, drift) still reads as a push:
   tare windows see only what happened before them. ``trigger_ns`` is the first sample above the
   threshold; ``onset_ns`` walks back from it (``backtrack``) to where the force left the noise
   band, which is where contact began (to within half the filter window). ``end_ns`` walks forward
   the same way from the last sample above the threshold.
5. ``f_max_n`` = max ||f|| over the push (the study's label), ``peak_ns`` its time, ``plateau_n``
   the median over the sliding part: from the peak to where the final drop (the release) begins,
   samples below ``plateau_floor * f_max_n`` left out; ``plateau_s`` is that part's length and
   ``duration_s`` runs from onset to end.
6. **Outcome guess** from the shape, which a person's label overrides: force held near the robot's
   limit (``f_max >= limit_fraction * force_limit_n`` and ``plateau >= hold_ratio * f_max``) means
   the rock did not move; a peak falling to a lower plateau (``plateau <= drop_ratio * f_max`` held
   for ``min_plateau_s``: static then kinetic friction) means it moved; a long push
   (``moved_below_limit_s``) that never came near the limit also means it moved (a
   position-controlled arm builds force against a rock that does not give way). Anything else is
   ``"unknown"``.

Health (warnings, never exceptions for bad data): no samples, a flat signal (the sensor is not
connected or not publishing real data), a saturated sensor (an axis pinned at its extreme value for
``saturation_samples`` samples, or beyond ``sensor_range_n``: the peak is then a lower bound), no
push found, a tare window that is not quiet, non-finite (or beyond 1e9 N) samples dropped, stamps
out of order. No trace of the right shape and dtype makes the detector raise (property-tested).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from workbench.core.errors import FeatureError
from workbench.core.params import Interval, OneOf, validate_dataclass

__all__ = ["PushConfig", "PushDetection", "PushEvent", "PushOutcome", "detect_pushes", "moving_average"]

PushOutcome = Literal["moved", "not_moved", "unknown"]
TareMode = Literal["start", "local"]

FloatArray = npt.NDArray[np.float64]

_POS = Interval(float, 0, None, closed="neither")
_NONNEG = Interval(float, 0, None)
_FRACTION = Interval(float, 0, 1, closed="neither")
_MIN_TARE_SAMPLES = 3
_RELEASE_FRACTION = 0.8
#: No force sensor reads a giganewton: larger values are corrupt samples (their sums overflow).
_MAX_FORCE_N = 1e9


@dataclass(frozen=True)
class PushConfig:
    """Parameters of :func:`detect_pushes` (see the module docstring for what each step does).

    ``force_limit_n`` is the arm's force limit (the study's delta, 20 N; ``None`` when unknown: the
    "held at the limit" rule is then never used). ``sensor_range_n``: the sensor's rated range per
    axis, if known, for the saturation check.
    """

    tare_s: float = 0.5
    tare: TareMode = "local"
    min_force_n: float = 0.5
    k_sigma: float = 4.0
    smooth_s: float = 0.02
    backtrack: bool = True
    min_duration_s: float = 0.05
    merge_gap_s: float = 0.1
    plateau_floor: float = 0.25
    force_limit_n: float | None = 20.0
    limit_fraction: float = 0.9
    hold_ratio: float = 0.9
    drop_ratio: float = 0.85
    min_plateau_s: float = 0.2
    moved_below_limit_s: float = 1.0
    saturation_samples: int = 5
    sensor_range_n: float | None = None

    def __post_init__(self) -> None:
        validate_dataclass(self, {
            "tare_s": _POS, "tare": OneOf(("start", "local")), "min_force_n": _POS, "k_sigma": _NONNEG,
            "smooth_s": _NONNEG, "backtrack": OneOf((True, False)), "min_duration_s": _NONNEG,
            "merge_gap_s": _NONNEG, "plateau_floor": Interval(float, 0, 1, closed="left"),
            "limit_fraction": _FRACTION, "hold_ratio": Interval(float, 0, 1),
            "drop_ratio": Interval(float, 0, 1), "min_plateau_s": _NONNEG, "moved_below_limit_s": _POS,
            "saturation_samples": Interval(int, 2, None),
        }, prefix="push.")
        if self.force_limit_n is not None:
            validate_dataclass(self, {"force_limit_n": _POS}, prefix="push.")
        if self.sensor_range_n is not None:
            validate_dataclass(self, {"sensor_range_n": _POS}, prefix="push.")


@dataclass(frozen=True)
class PushEvent:
    """One push. Times are on the clock of the stamps given (ns), forces are tared magnitudes (N).

    ``event``: 0-based index in time order. ``baseline_n``: magnitude of the tare vector
    ``baseline_force_n``; ``noise_n`` and ``threshold_n``: the noise and contact threshold used.
    ``ended_in_contact``: the recording stopped while the force was still above the threshold (the
    push may have gone on). ``saturated``: the sensor saturated during the push (``f_max_n`` is a
    lower bound).
    """

    event: int
    onset_ns: int
    trigger_ns: int
    peak_ns: int
    end_ns: int
    f_max_n: float
    f_max_raw_n: float
    plateau_n: float
    plateau_s: float
    duration_s: float
    outcome_guess: PushOutcome
    baseline_force_n: tuple[float, float, float]
    baseline_n: float
    noise_n: float
    threshold_n: float
    n_samples: int
    ended_in_contact: bool
    saturated: bool


@dataclass(frozen=True)
class PushDetection:
    """Everything :func:`detect_pushes` found in one force stream.

    ``baseline_force_n``, ``noise_n``, ``threshold_n``: the start-of-recording tare and threshold;
    ``sample_rate_hz``: from the median sample period (0 with fewer than two samples); ``flat``,
    ``saturated``: the health flags behind the matching warnings.
    """

    events: tuple[PushEvent, ...]
    warnings: tuple[str, ...]
    n_samples: int
    sample_rate_hz: float
    baseline_force_n: tuple[float, float, float]
    noise_n: float
    threshold_n: float
    flat: bool
    saturated: bool

    @property
    def f_max_n(self) -> float | None:
        """The largest filtered peak over all pushes (the run's label), None without a push."""
        return max((e.f_max_n for e in self.events), default=None)


def moving_average(values: npt.ArrayLike, window: int) -> FloatArray:
    """Centred moving average of ``values`` (n,) or (n, k) along axis 0 over ``window`` samples.

    At the ends the window shrinks to the samples available, so the output has the input's shape
    and a constant input comes out unchanged.
    """
    x = np.asarray(values, dtype=np.float64)
    if window < 1:
        raise FeatureError(f"moving_average window must be >= 1 sample; got {window}")
    if window == 1 or x.shape[0] == 0:
        return x.copy()
    n = x.shape[0]
    left = window // 2
    right = window - left - 1
    csum = np.concatenate([np.zeros((1, *x.shape[1:])), np.cumsum(x, axis=0)], axis=0)
    idx = np.arange(n)
    lo = np.clip(idx - left, 0, n)
    hi = np.clip(idx + right + 1, 0, n)
    count = (hi - lo).astype(np.float64)
    if x.ndim > 1:
        count = count.reshape(-1, *([1] * (x.ndim - 1)))
    return np.asarray((csum[hi] - csum[lo]) / count, dtype=np.float64)


def _as_inputs(stamp_ns: npt.ArrayLike, force_n: npt.ArrayLike) -> tuple[npt.NDArray[np.int64], FloatArray]:
    t = np.asarray(stamp_ns)
    f = np.asarray(force_n, dtype=np.float64)
    if t.ndim != 1:
        raise FeatureError(f"stamp_ns must be 1-D; got shape {t.shape}")
    if t.size and not np.issubdtype(t.dtype, np.integer):
        raise FeatureError(f"stamp_ns must hold integer nanoseconds; got dtype {t.dtype}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise FeatureError(f"force_n must have shape (n, 3); got {f.shape}")
    if f.shape[0] != t.shape[0]:
        raise FeatureError(f"stamp_ns has {t.shape[0]} samples but force_n has {f.shape[0]}")
    return t.astype(np.int64), f


def _runs(mask: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(first, last) index of every run of True."""
    if not mask.any():
        return []
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _longest_run(mask: npt.NDArray[np.bool_]) -> int:
    return max((b - a + 1 for a, b in _runs(mask)), default=0)


def _saturation(force: FloatArray, config: PushConfig) -> tuple[npt.NDArray[np.bool_], str | None]:
    """Per-sample saturation mask and a warning naming the worst axis (None when not saturated)."""
    sat = np.zeros(force.shape[0], dtype=bool)
    notes: list[str] = []
    for j, axis in enumerate(("fx", "fy", "fz")):
        col = force[:, j]
        for extreme in (col.max(), col.min()):
            if extreme == 0.0:
                continue
            pinned = col == extreme
            longest = _longest_run(pinned)
            if longest >= config.saturation_samples:
                sat |= pinned
                notes.append(f"{axis} stuck at {extreme:.4g} N for {longest} samples")
        if config.sensor_range_n is not None:
            beyond = np.abs(col) >= config.sensor_range_n
            if beyond.any():
                sat |= beyond
                notes.append(f"{axis} reaches the sensor range {config.sensor_range_n:g} N in "
                             f"{int(beyond.sum())} samples")
    if not notes:
        return sat, None
    return sat, "force sensor saturated (" + "; ".join(notes) + "): f_max is a lower bound"


def _tare(force_raw: FloatArray, force_s: FloatArray, window: npt.NDArray[np.intp]
          ) -> tuple[FloatArray, float]:
    baseline = np.median(force_raw[window], axis=0)
    dev = np.linalg.norm(force_s[window] - baseline, axis=1)
    return np.asarray(baseline, dtype=np.float64), float(np.sqrt(np.mean(dev * dev)))


def _empty(warnings: list[str], n: int, rate: float = 0.0, flat: bool = False) -> PushDetection:
    return PushDetection((), tuple(warnings), n, rate, (0.0, 0.0, 0.0), 0.0, 0.0, flat, False)


def detect_pushes(stamp_ns: npt.ArrayLike, force_n: npt.ArrayLike,
                  config: PushConfig | None = None) -> PushDetection:
    """Find the pushes in one force stream.

    ``stamp_ns`` (n,) integer time stamps in ns (any clock: results are on the same clock);
    ``force_n`` (n, 3) forces in N in the sensor frame. Samples need not be sorted. Raises
    :class:`FeatureError` only for arrays of the wrong shape or type; data problems are warnings.
    """
    cfg = config or PushConfig()
    t, f = _as_inputs(stamp_ns, force_n)
    warnings: list[str] = []
    if t.size == 0:
        return _empty(["no force samples: the run has no wrench data"], 0)
    valid = (np.abs(f) <= _MAX_FORCE_N).all(axis=1)  # False for NaN and infinities too
    if not valid.all():
        warnings.append(f"{int((~valid).sum())} force sample(s) with NaN, infinite or impossible "
                        f"(beyond {_MAX_FORCE_N:g} N) values dropped")
        t, f = t[valid], f[valid]
        if t.size == 0:
            return _empty([*warnings, "no finite force samples"], 0)
    if np.any(np.diff(t) < 0):
        warnings.append("force samples were out of time order; sorted by stamp")
        order = np.argsort(t, kind="stable")
        t, f = t[order], f[order]
    n = int(t.size)
    diffs = np.diff(t)
    period_ns = float(np.median(diffs)) if n > 1 else 0.0
    rate = 1e9 / period_ns if period_ns > 0 else 0.0
    if n < 2 * _MIN_TARE_SAMPLES:
        return _empty([*warnings, f"only {n} force sample(s): too few to find a push"], n, rate)
    if float(np.ptp(f, axis=0).max()) == 0.0:
        return _empty([*warnings, f"flat force signal: all {n} samples read {tuple(f[0].round(4))} N "
                                  "(sensor not connected or not streaming real data?)"], n, rate, flat=True)
    sat_mask, sat_note = _saturation(f, cfg)
    if sat_note:
        warnings.append(sat_note)

    window = max(1, round(cfg.smooth_s * 1e9 / period_ns)) if period_ns > 0 else 1
    fs = moving_average(f, window)
    tare_idx = np.flatnonzero(t < t[0] + round(cfg.tare_s * 1e9))
    if tare_idx.size < _MIN_TARE_SAMPLES:
        tare_idx = np.arange(_MIN_TARE_SAMPLES)
        warnings.append(f"tare window of {cfg.tare_s:g} s holds fewer than {_MIN_TARE_SAMPLES} samples; "
                        f"tared on the first {_MIN_TARE_SAMPLES}")
    baseline0, noise0 = _tare(f, fs, tare_idx)
    threshold0 = max(cfg.min_force_n, cfg.k_sigma * noise0)
    mag0 = np.linalg.norm(fs - baseline0, axis=1)
    if float(mag0[tare_idx].max()) > threshold0:
        warnings.append(f"force changes by {float(mag0[tare_idx].max()):.3g} N inside the tare window "
                        f"(first {cfg.tare_s:g} s): is the tool in contact when the recording starts?")

    segments = _segments(t, mag0 > threshold0, cfg)
    events: list[PushEvent] = []
    prev_end = -1
    for k, (a, b) in enumerate(segments):
        limit = segments[k + 1][0] if k + 1 < len(segments) else n
        ev = _measure(t, f, fs, a, b, prev_end, limit, window, tare_idx, sat_mask, cfg, len(events))
        if ev is None:
            continue
        event, end_idx = ev
        events.append(event)
        prev_end = end_idx
    if not events:
        warnings.append(f"no push found: the tared force never stayed above {threshold0:.3g} N for "
                        f"{cfg.min_duration_s:g} s")
    return PushDetection(tuple(events), tuple(warnings), n, rate,
                         (float(baseline0[0]), float(baseline0[1]), float(baseline0[2])), noise0, threshold0,
                         False, sat_note is not None)


def _segments(t: npt.NDArray[np.int64], above: npt.NDArray[np.bool_],
              cfg: PushConfig) -> list[tuple[int, int]]:
    """Runs of samples above the threshold, merged across short gaps, short ones dropped."""
    merged: list[tuple[int, int]] = []
    gap_ns = cfg.merge_gap_s * 1e9
    for a, b in _runs(above):
        if merged and t[a] - t[merged[-1][1]] <= gap_ns:
            merged[-1] = (merged[-1][0], b)
        else:
            merged.append((a, b))
    min_ns = cfg.min_duration_s * 1e9
    return [(a, b) for a, b in merged if t[b] - t[a] >= min_ns]


def _measure(t: npt.NDArray[np.int64], f: FloatArray, fs: FloatArray, a: int, b: int, prev_end: int,
             limit: int, window: int, tare_idx: npt.NDArray[np.intp], sat_mask: npt.NDArray[np.bool_],
             cfg: PushConfig, index: int) -> tuple[PushEvent, int] | None:
    """Measure the push whose samples above the start-of-recording threshold span [a, b]."""
    lo = prev_end + 1
    baseline, noise = _tare(f, fs, tare_idx)
    onset = _walk_back(np.linalg.norm(fs - baseline, axis=1), a, lo, _level(noise, cfg))
    if cfg.tare == "local":
        guard = onset - window  # the filter spreads the contact back by half a window
        start_ns = t[max(guard, 0)] - round(cfg.tare_s * 1e9)
        local = np.arange(max(lo, 0), max(guard, 0))
        local = local[t[local] >= start_ns]
        if local.size >= _MIN_TARE_SAMPLES:
            baseline, noise = _tare(f, fs, local)
    threshold = max(cfg.min_force_n, cfg.k_sigma * noise)
    level = _level(noise, cfg)
    mag = np.linalg.norm(fs - baseline, axis=1)
    inside = np.flatnonzero(mag[a:b + 1] > threshold)
    if inside.size == 0:
        return None  # above the start tare only: drift or a changed tool weight, not a push
    trigger, last = a + int(inside[0]), a + int(inside[-1])
    if t[last] - t[trigger] < cfg.min_duration_s * 1e9:
        return None
    onset = _walk_back(mag, trigger, lo, level) if cfg.backtrack else trigger
    end = last
    while end + 1 < limit and mag[end + 1] > level:
        end += 1
    # The walks may pass samples above the threshold outside [a, b] (a run too short to be a push of
    # its own, or one that only the local tare lifts over it): they are part of this push, so the
    # trigger and the last sample above the threshold are taken over [onset, end], which keeps
    # trigger <= peak <= last (a peak past ``last`` broke the release search: issue 13).
    above = onset + np.flatnonzero(mag[onset:end + 1] > threshold)
    trigger, last = int(above[0]), int(above[-1])
    span = slice(onset, end + 1)
    peak = onset + int(np.argmax(mag[span]))
    f_max = float(mag[peak])
    f_max_raw = float(np.linalg.norm(f[span] - baseline, axis=1).max())
    ended_in_contact = end == t.size - 1 and bool(mag[end] > threshold)
    release = last if ended_in_contact else _release_start(mag, peak, last)
    post = mag[peak:release + 1]
    plateau = float(np.median(post[post >= cfg.plateau_floor * f_max]))
    plateau_s = float(t[release] - t[peak]) / 1e9
    duration_s = float(t[end] - t[onset]) / 1e9
    outcome = _outcome(f_max, plateau, plateau_s, duration_s, cfg)
    event = PushEvent(
        event=index, onset_ns=int(t[onset]), trigger_ns=int(t[trigger]), peak_ns=int(t[peak]),
        end_ns=int(t[end]), f_max_n=f_max, f_max_raw_n=f_max_raw, plateau_n=plateau, plateau_s=plateau_s,
        duration_s=duration_s,
        outcome_guess=outcome, baseline_force_n=(float(baseline[0]), float(baseline[1]), float(baseline[2])),
        baseline_n=float(np.linalg.norm(baseline)), noise_n=noise, threshold_n=threshold,
        n_samples=end - onset + 1, ended_in_contact=ended_in_contact, saturated=bool(sat_mask[span].any()),
    )
    return event, end


def _level(noise: float, cfg: PushConfig) -> float:
    """The noise band the onset and end walk to: twice the noise, at least 5 % of the force floor."""
    return max(2.0 * noise, 0.05 * cfg.min_force_n)


def _walk_back(mag: FloatArray, start: int, lo: int, level: float) -> int:
    i = start
    while i - 1 >= lo and mag[i - 1] > level:
        i -= 1
    return i


def _release_start(mag: FloatArray, peak: int, last: int) -> int:
    """Where the final drop of a push begins: the last sample after the peak still at
    ``_RELEASE_FRACTION`` of the median force after the peak (the release is short next to a
    plateau, so that median is about the plateau's level)."""
    post = mag[peak:last + 1]
    held = np.flatnonzero(post >= _RELEASE_FRACTION * float(np.median(post)))
    return peak + int(held[-1])


def _outcome(f_max: float, plateau: float, plateau_s: float, duration_s: float,
             cfg: PushConfig) -> PushOutcome:
    ratio = plateau / f_max if f_max > 0 else math.nan
    at_limit = cfg.force_limit_n is not None and f_max >= cfg.limit_fraction * cfg.force_limit_n
    if at_limit and ratio >= cfg.hold_ratio:
        return "not_moved"
    if ratio <= cfg.drop_ratio and plateau_s >= cfg.min_plateau_s:
        return "moved"
    if cfg.force_limit_n is not None and not at_limit and duration_s >= cfg.moved_below_limit_s:
        return "moved"
    return "unknown"
