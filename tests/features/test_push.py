"""Push events: the detector finds contact onset, peak force and outcome on synthetic force streams
with bias, noise and a clock offset, stays silent on flat and pure-noise streams, and matches what a
person sees in the real ATI Net F/T recording."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from workbench.core.errors import ConfigError, FeatureError
from workbench.features.push import PushConfig, PushDetection, detect_pushes, moving_average

T0_NS = 1_700_000_000_000_000_000
REALBAGS = Path(__file__).resolve().parents[2] / ".." / "shared" / "realbags"


@dataclass(frozen=True)
class Truth:
    onset_ns: int
    peak_ns: int
    f_max_n: float


def push_signal(*, rate_hz: float = 500.0, clock_offset_ns: int = -350_000_000, pre_s: float = 1.5,
                ramp_n_s: float = 60.0, peak_n: float = 15.0, plateau_n: float | None = None,
                drop_s: float = 0.2, hold_s: float = 1.0, release_s: float = 0.05, post_s: float = 0.5,
                bias_n: tuple[float, float, float] = (0.8, -0.5, 1.2), noise_n: float = 0.15,
                direction: tuple[float, float, float] = (0.6, -0.8, 0.0), seed: int = 0,
                start_s: float = 0.0) -> tuple[np.ndarray, np.ndarray, Truth]:
    """One push as an F/T sensor records it: quiet, a linear ramp to ``peak_n``, then either held
    (``plateau_n`` None: the rock does not move) or a drop to a kinetic ``plateau_n`` (it slides),
    then a release. Stamps are on the sensor's clock (log time + ``clock_offset_ns``)."""
    dt = 1.0 / rate_hz
    ramp_s = peak_n / ramp_n_s
    drop_s = drop_s if plateau_n is not None else 0.0
    total = pre_s + ramp_s + drop_s + hold_s + release_s + post_s
    t = np.arange(0.0, total, dt)
    mag = np.zeros_like(t)
    a = pre_s
    ramp = (t >= a) & (t < a + ramp_s)
    mag[ramp] = (t[ramp] - a) * ramp_n_s
    b = a + ramp_s
    level = peak_n if plateau_n is None else plateau_n
    drop = (t >= b) & (t < b + drop_s)
    mag[drop] = peak_n + (level - peak_n) * (t[drop] - b) / drop_s
    c = b + drop_s
    mag[(t >= c) & (t < c + hold_s)] = level
    d = c + hold_s
    rel = (t >= d) & (t < d + release_s)
    mag[rel] = level * (1 - (t[rel] - d) / release_s)
    u = np.asarray(direction) / np.linalg.norm(direction)
    rng = np.random.default_rng(seed)
    force = mag[:, None] * u + np.asarray(bias_n) + rng.normal(scale=noise_n, size=(t.size, 3))
    log_ns = T0_NS + np.round((t + start_s) * 1e9).astype(np.int64)
    stamp = log_ns + clock_offset_ns
    truth = Truth(int(T0_NS + round((a + start_s) * 1e9) + clock_offset_ns),
                  int(T0_NS + round((b + start_s) * 1e9) + clock_offset_ns), peak_n)
    return stamp, force, truth


SHAPES = {
    "held at the limit, 500 Hz": {"peak_n": 19.5, "hold_s": 2.0},
    "slides after breakaway, 500 Hz": {"peak_n": 12.0, "plateau_n": 7.0, "hold_s": 1.5},
    "light rock, 1 kHz": {"rate_hz": 1000.0, "peak_n": 5.0, "plateau_n": 3.5, "ramp_n_s": 40.0},
    "slow ramp, 500 Hz": {"peak_n": 18.0, "ramp_n_s": 25.0},
    "ATI-like, 100 Hz": {"rate_hz": 100.0, "peak_n": 6.0, "noise_n": 0.03, "bias_n": (0.03, 0.01, 0.02),
                         "ramp_n_s": 12.0, "hold_s": 0.2, "release_s": 0.1},
}


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("shape", list(SHAPES))
def test_onset_is_found_within_20_ms_and_the_peak_within_2_percent(shape: str, seed: int) -> None:
    stamp, force, truth = push_signal(seed=seed, **SHAPES[shape])  # type: ignore[arg-type]
    det = detect_pushes(stamp, force)
    assert len(det.events) == 1
    [ev] = det.events
    assert abs(ev.onset_ns - truth.onset_ns) <= 20_000_000
    assert abs(ev.f_max_n - truth.f_max_n) <= 0.02 * truth.f_max_n
    assert ev.trigger_ns >= ev.onset_ns
    assert ev.onset_ns < ev.peak_ns <= ev.end_ns


@pytest.mark.parametrize("seed", range(3))
def test_the_time_of_a_sharp_peak_is_found_within_20_ms(seed: int) -> None:
    stamp, force, truth = push_signal(peak_n=12.0, plateau_n=6.0, seed=seed)
    [ev] = detect_pushes(stamp, force).events
    assert abs(ev.peak_ns - truth.peak_ns) <= 20_000_000


def test_the_bias_and_the_tool_weight_are_tared_away() -> None:
    stamp, force, truth = push_signal(bias_n=(3.0, -2.0, 9.0))
    det = detect_pushes(stamp, force)
    assert det.baseline_force_n == pytest.approx((3.0, -2.0, 9.0), abs=0.05)
    assert det.events[0].baseline_n == pytest.approx(np.linalg.norm([3.0, -2.0, 9.0]), abs=0.05)
    assert abs(det.events[0].f_max_n - truth.f_max_n) <= 0.02 * truth.f_max_n


def test_the_threshold_is_the_force_floor_or_four_sigma_of_the_noise_whichever_is_larger() -> None:
    quiet = detect_pushes(*push_signal(noise_n=0.01)[:2])
    noisy = detect_pushes(*push_signal(noise_n=0.6)[:2])
    assert quiet.threshold_n == 0.5
    assert noisy.threshold_n == pytest.approx(4 * noisy.noise_n)
    assert noisy.threshold_n > 0.5
    assert detect_pushes(*push_signal()[:2], PushConfig(min_force_n=2.0)).threshold_n == 2.0


@pytest.mark.parametrize("rate_hz", [100.0, 500.0, 1000.0])
@pytest.mark.parametrize("noise_n", [0.02, 0.15, 0.5])
def test_pure_noise_never_reports_a_push(rate_hz: float, noise_n: float) -> None:
    rng = np.random.default_rng(int(rate_hz + 100 * noise_n))
    n = int(60 * rate_hz)  # a minute of a resting sensor
    stamp = T0_NS + np.round(np.arange(n) / rate_hz * 1e9).astype(np.int64)
    force = np.array([0.8, -0.5, 1.2]) + rng.normal(scale=noise_n, size=(n, 3))
    det = detect_pushes(stamp, force)
    assert det.events == ()
    assert any("no push found" in w for w in det.warnings)
    assert det.f_max_n is None


@pytest.mark.parametrize("value", [(0.0, 0.0, 0.0), (0.31, -0.2, 9.81)])
def test_a_flat_signal_gets_a_health_warning_and_no_push(value: tuple[float, float, float]) -> None:
    stamp = T0_NS + np.arange(2000, dtype=np.int64) * 2_000_000
    det = detect_pushes(stamp, np.tile(value, (2000, 1)))
    assert det.events == ()
    assert det.flat
    assert any("flat force signal" in w for w in det.warnings)


def test_no_samples_and_too_few_samples_are_warnings_not_errors() -> None:
    empty = detect_pushes(np.empty(0, dtype=np.int64), np.empty((0, 3)))
    assert empty.events == ()
    assert "no force samples" in empty.warnings[0]
    few = detect_pushes(np.arange(3, dtype=np.int64), np.ones((3, 3)))
    assert few.events == ()
    assert "too few" in few.warnings[0]


def test_a_saturated_sensor_is_flagged_and_the_peak_is_a_lower_bound() -> None:
    stamp, force, _ = push_signal(peak_n=30.0, direction=(1.0, 0.0, 0.0))
    clipped = force.copy()
    clipped[:, 0] = np.minimum(clipped[:, 0], 25.0)
    det = detect_pushes(stamp, clipped)
    assert det.saturated
    assert any("saturated" in w and "fx" in w for w in det.warnings)
    [ev] = det.events
    assert ev.saturated
    assert ev.f_max_n < 30.0
    assert not detect_pushes(stamp, force).saturated


def test_the_rated_sensor_range_also_counts_as_saturation() -> None:
    stamp, force, _ = push_signal(peak_n=15.0)
    assert detect_pushes(stamp, force, PushConfig(sensor_range_n=10.0)).saturated


def test_several_pushes_in_one_run_are_separate_events_in_time_order() -> None:
    parts = [push_signal(peak_n=p, seed=i, start_s=s, clock_offset_ns=0)
             for i, (p, s) in enumerate([(8.0, 0.0), (14.0, 5.0), (11.0, 10.0)])]
    stamp = np.concatenate([p[0] for p in parts])
    force = np.concatenate([p[1] for p in parts])
    det = detect_pushes(stamp, force)
    assert [e.event for e in det.events] == [0, 1, 2]
    for ev, (_s, _f, truth) in zip(det.events, parts, strict=True):
        assert abs(ev.onset_ns - truth.onset_ns) <= 20_000_000
        assert abs(ev.f_max_n - truth.f_max_n) <= 0.02 * truth.f_max_n
    assert det.f_max_n == pytest.approx(14.0, rel=0.02)


def test_ringing_after_a_release_is_part_of_the_push_not_a_new_one() -> None:
    stamp, force, _ = push_signal(rate_hz=100.0, noise_n=0.03, peak_n=3.0, ramp_n_s=10.0, hold_s=0.2,
                                  release_s=0.01, direction=(0.0, -1.0, 0.0))
    release = int(np.flatnonzero(np.abs(force[:, 1] + 0.5) > 1.0)[-1])
    ring = np.array([0.9, -0.7, 0.8, -0.5, 0.6, -0.3])  # alternating, like the ATI recording
    force[release + 2:release + 2 + ring.size, 1] += ring
    assert len(detect_pushes(stamp, force).events) == 1


def test_unsorted_and_non_finite_samples_are_handled_with_warnings() -> None:
    stamp, force, truth = push_signal()
    order = np.random.default_rng(1).permutation(stamp.size)
    force = force.copy()
    force[10] = np.nan
    det = detect_pushes(stamp[order], force[order])
    assert any("NaN" in w for w in det.warnings)
    assert any("sorted" in w for w in det.warnings)
    assert abs(det.events[0].onset_ns - truth.onset_ns) <= 20_000_000


def test_the_outcome_guess_reads_the_signal_shape() -> None:
    held = detect_pushes(*push_signal(peak_n=19.5, hold_s=2.0)[:2]).events[0]
    slid = detect_pushes(*push_signal(peak_n=12.0, plateau_n=7.0, hold_s=1.5)[:2]).events[0]
    light = detect_pushes(*push_signal(peak_n=3.0, ramp_n_s=30.0, hold_s=2.0)[:2]).events[0]
    tap = detect_pushes(*push_signal(peak_n=5.0, hold_s=0.1)[:2]).events[0]
    assert held.outcome_guess == "not_moved"
    assert slid.outcome_guess == "moved"
    assert slid.plateau_n == pytest.approx(7.0, rel=0.03)
    assert light.outcome_guess == "moved"  # a long push that never came near the 20 N limit
    assert tap.outcome_guess == "unknown"  # too short to tell
    unknown_limit = PushConfig(force_limit_n=None)
    assert detect_pushes(*push_signal(peak_n=19.5, hold_s=2.0)[:2], unknown_limit).events[0].outcome_guess \
        == "unknown"


def test_a_push_that_outlasts_the_recording_ends_in_contact() -> None:
    stamp, force, _ = push_signal(peak_n=19.5, hold_s=2.0, release_s=0.0, post_s=0.0)
    [ev] = detect_pushes(stamp, force).events
    assert ev.ended_in_contact
    assert ev.end_ns == stamp[-1]
    assert ev.outcome_guess == "not_moved"


def test_the_raw_peak_is_kept_beside_the_filtered_one() -> None:
    stamp, force, _ = push_signal(peak_n=19.5, hold_s=2.0)
    filtered = detect_pushes(stamp, force).events[0]
    raw = detect_pushes(stamp, force, PushConfig(smooth_s=0.0)).events[0]
    assert filtered.f_max_raw_n > filtered.f_max_n  # noise lifts the raw maximum of a long plateau
    assert raw.f_max_n == raw.f_max_raw_n
    assert raw.f_max_raw_n == pytest.approx(filtered.f_max_raw_n, abs=0.01)  # tare windows differ a little


def test_moving_average_keeps_shape_and_constants() -> None:
    x = np.arange(10, dtype=float)
    assert moving_average(x, 1).tolist() == x.tolist()
    assert moving_average(np.full((7, 3), 2.5), 4).tolist() == np.full((7, 3), 2.5).tolist()
    assert moving_average(x, 3)[1:-1].tolist() == pytest.approx(x[1:-1].tolist())
    with pytest.raises(FeatureError):
        moving_average(x, 0)


def test_bad_arrays_and_bad_config_values_are_errors() -> None:
    with pytest.raises(FeatureError, match=r"shape \(n, 3\)"):
        detect_pushes(np.arange(5), np.ones((5, 2)))
    with pytest.raises(FeatureError, match="integer nanoseconds"):
        detect_pushes(np.arange(5, dtype=float), np.ones((5, 3)))
    with pytest.raises(ConfigError, match=r"'push\.min_force_n' must be a float in"):
        PushConfig(min_force_n=-1.0)
    with pytest.raises(ConfigError, match=r"push\.force_limit_n"):
        PushConfig(force_limit_n=0.0)


def test_a_peak_after_the_last_sample_above_the_threshold_is_measured_not_an_error() -> None:
    # Issue 13 (workbench demo --seed 1, run sim_downhill_rock5_run053): a 0.5 kg rock sliding
    # downhill needs about 0.4 N, just under the 0.5 N threshold, so the force chatters across it.
    # Two crossings 50 ms apart make a push; the force stays out of the noise band after them, so its
    # end walks on past a later, higher crossing too short to be a push of its own: that peak lay after
    # the push's last sample above the threshold and the release search raised IndexError.
    rate_hz, noise_n = 500.0, 0.01
    t = np.arange(0.0, 3.0, 1 / rate_hz)
    mag = np.where((t >= 1.0) & (t < 2.0), 0.4, 0.0)
    for start_s, top_n in ((1.20, 0.7), (1.27, 0.7), (1.60, 0.9)):  # 20 ms each
        mag[(t >= start_s) & (t < start_s + 0.02)] = top_n
    force = np.column_stack([mag, np.zeros_like(t), np.zeros_like(t)]) + np.array([0.3, -0.2, 4.1])
    force += np.random.default_rng(53).normal(scale=noise_n, size=force.shape)
    stamp = T0_NS + np.round(t * 1e9).astype(np.int64)
    [ev] = detect_pushes(stamp, force).events
    assert abs(ev.onset_ns - (T0_NS + 1_000_000_000)) <= 20_000_000
    assert abs(ev.peak_ns - (T0_NS + 1_610_000_000)) <= 20_000_000
    assert ev.f_max_n == pytest.approx(0.9, rel=0.05)
    assert ev.trigger_ns <= ev.peak_ns <= ev.end_ns
    assert abs(ev.end_ns - (T0_NS + 2_000_000_000)) <= 20_000_000


# --- any trace at all ---------------------------------------------------------------------------------

_PERIODS_NS = (1_000_000, 2_000_000, 10_000_000)


@st.composite
def _stamps(draw: st.DrawFn, n: int) -> np.ndarray:
    period = draw(st.sampled_from(_PERIODS_NS))
    t = T0_NS + np.arange(n, dtype=np.int64) * period
    kind = draw(st.sampled_from(["regular", "gaps", "shuffled", "duplicates", "random"]))
    if n == 0 or kind == "regular":
        return t
    if kind == "gaps":
        for j in draw(st.lists(st.integers(0, n - 1), max_size=4)):
            t[j:] += draw(st.sampled_from([40 * period, 2_000_000_000, 10**12]))
    elif kind == "shuffled":
        t = t[np.random.default_rng(draw(st.integers(0, 2**16))).permutation(n)]
    elif kind == "duplicates":
        t = t // (period * draw(st.sampled_from([2, 5, 1000]))) * period
    else:  # anywhere on the int64 clock (differences still fit in int64)
        t = np.asarray(draw(st.lists(st.integers(-4 * 10**18, 4 * 10**18), min_size=n, max_size=n)),
                       dtype=np.int64)
    return t


@st.composite
def _force_traces(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    """Stamps and forces: a resting sensor with bias and noise, then up to four disturbances; or a
    light contact chattering about the threshold after a quiet tare window (issue 13's shape, rare
    among arbitrary draws)."""
    light = draw(st.booleans())
    n = 2500 if light else draw(st.sampled_from([0, 1, 2, 5, 6, 7, 50, 400, 2500]))
    t = T0_NS + np.arange(n, dtype=np.int64) * 2_000_000 if light else draw(_stamps(n))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    bias = np.asarray(draw(st.tuples(*[st.floats(-20, 20)] * 3)))
    noise = 0.07 if light else draw(st.sampled_from([0.0, 0.01, 0.07, 0.15, 2.0]))
    f = bias + rng.normal(scale=noise, size=(n, 3)) if noise else np.tile(bias, (n, 1))
    if light:
        a, k = draw(st.integers(300, 1500)), draw(st.integers(5, 60))
        wobble = np.convolve(rng.normal(size=n - a + k), np.ones(k) / np.sqrt(k), "valid")[: n - a]
        f[a:, draw(st.integers(0, 2))] += 0.42 + 0.1 * wobble
    for _ in range(draw(st.integers(0, 4)) if n else 0):
        shape = draw(st.sampled_from(["push", "step", "spike", "nan", "inf", "huge", "ends_mid_push",
                                      "chatter"]))
        a = draw(st.integers(0, n - 1))
        b = draw(st.integers(a, n - 1))
        amp = draw(st.sampled_from([0.3, 0.5, 0.51, 5.0, 20.0, 1e6]))
        axis = draw(st.integers(0, 2))
        if shape == "push":
            f[a:b + 1, axis] += amp * np.sin(np.linspace(0, np.pi, b - a + 1))
        elif shape == "step":
            f[a:, axis] += amp
        elif shape == "spike":
            f[a, axis] += amp
        elif shape == "nan":
            f[a:b + 1, axis] = np.nan
        elif shape == "inf":
            f[a, axis] = draw(st.sampled_from([np.inf, -np.inf, 1e300]))
        elif shape == "huge":
            f[a:b + 1] = 1e6
        elif shape == "ends_mid_push":
            f[a:, axis] += np.linspace(0, amp, n - a)
        else:  # a light contact wobbling about the 0.5 N threshold (the issue 13 shape)
            k = int(draw(st.integers(5, 60)))
            wobble = np.convolve(rng.normal(size=b - a + k), np.ones(k) / np.sqrt(k), "valid")[: b - a + 1]
            f[a:b + 1, axis] += 0.42 + 0.1 * wobble
    return t, f


_CONFIGS = st.builds(
    PushConfig, tare=st.sampled_from(["start", "local"]), smooth_s=st.sampled_from([0.0, 0.02, 0.5]),
    backtrack=st.booleans(), min_duration_s=st.sampled_from([0.0, 0.05]),
    merge_gap_s=st.sampled_from([0.0, 0.1, 5.0]))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_force_traces(), _CONFIGS)
def test_the_detector_never_raises_on_any_trace_and_its_events_are_well_formed(
        trace: tuple[np.ndarray, np.ndarray], config: PushConfig) -> None:
    stamp, force = trace
    det = detect_pushes(stamp, force, config)
    kept = stamp[(np.abs(force) <= 1e9).all(axis=1)] if stamp.size else stamp
    previous_end = None
    for k, ev in enumerate(det.events):
        assert ev.event == k
        assert kept.min() <= ev.onset_ns <= ev.trigger_ns <= ev.peak_ns <= ev.end_ns <= kept.max()
        assert previous_end is None or ev.onset_ns >= previous_end  # in time order, not overlapping
        previous_end = ev.end_ns
        for value in (ev.f_max_n, ev.f_max_raw_n, ev.plateau_n, ev.plateau_s, ev.duration_s, ev.noise_n):
            assert math.isfinite(value)
        assert ev.f_max_n > ev.threshold_n
        assert ev.plateau_s >= 0
        assert ev.duration_s >= 0
        assert ev.n_samples >= 1
    assert det.f_max_n is None or math.isfinite(det.f_max_n)


# --- the real ATI Net F/T recording ------------------------------------------------------------
#
# /work/shared/realbags/ros1-pnpush-netft/ft_test.bag: /netft_data at 100 Hz (1340 samples over
# 13.4 s), already tared by the driver (bias about 0.03 N, noise about 0.05 N RMS). Printed sample by
# sample (times from the first sample's header stamp), a person sees five pushes, all along -y:
#
#   push  force leaves noise  first > 0.5 N  peak            release / end
#   A     4.20 s              4.28 s         2.70 N, 4.47 s  sharp drop at 4.56 s, ringing to 4.70 s
#   B     5.66 s              5.73 s         5.58 N, 6.19 s  smooth, back to 0.3 N at 6.33 s
#   C     7.45 s              7.50 s         3.14 N, 7.86 s  flat top 3.0-3.1 N, drop at 7.97 s, ringing
#   D     9.03 s              9.04 s         4.75 N, 9.18 s  back to 0.4 N at 9.32 s
#   E     9.63 s              9.64 s         4.36 N, 9.78 s  back to 0.4 N at 9.87 s
#
# D and E are 0.3 s apart with quiet samples between them: two pushes. The pushes are short (0.1 to
# 0.5 s) and far below a 20 N limit, so nothing in the shape says whether the object moved.
ATI_PUSHES = [  # (first > 0.5 N s, peak s, peak N, release s)
    (4.28, 4.47, 2.70, 4.56),
    (5.73, 6.19, 5.58, 6.33),
    (7.50, 7.86, 3.14, 7.97),
    (9.04, 9.18, 4.75, 9.32),
    (9.64, 9.78, 4.36, 9.87),
]


def _ati() -> tuple[np.ndarray, np.ndarray]:
    bag = REALBAGS / "ros1-pnpush-netft" / "ft_test.bag"
    if not bag.is_file():
        pytest.skip(f"../shared/realbags not present: {bag} is needed for the real-sensor check")
    from workbench.decode import MessageTypes, decode_wrench
    from workbench.io import open_bag

    stamps, forces = [], []
    with open_bag(bag) as reader:
        types = MessageTypes(reader.connections)
        for msg in reader.messages():
            if msg.connection.topic == "/netft_data":
                w = decode_wrench(msg, types)
                stamps.append(w.header_stamp_ns)
                forces.append(w.force_n)
    return np.asarray(stamps, dtype=np.int64), np.asarray(forces)


@pytest.mark.realbags
def test_the_real_ati_recording_gives_the_five_pushes_a_person_sees() -> None:
    stamp, force = _ati()
    assert stamp.size == 1340
    det = detect_pushes(stamp, force)
    assert det.warnings == ()
    assert det.threshold_n == 0.5
    assert det.noise_n < 0.1
    assert len(det.events) == len(ATI_PUSHES)
    t0 = stamp[0]
    for ev, (trigger_s, peak_s, peak_n, release_s) in zip(det.events, ATI_PUSHES, strict=True):
        assert abs((ev.trigger_ns - t0) / 1e9 - trigger_s) <= 0.02
        assert (ev.onset_ns - t0) / 1e9 <= trigger_s
        assert abs((ev.peak_ns - t0) / 1e9 - peak_s) <= 0.02
        assert ev.f_max_n == pytest.approx(peak_n, rel=0.02)
        assert ev.f_max_raw_n == pytest.approx(peak_n, rel=0.01)
        assert release_s <= (ev.end_ns - t0) / 1e9 <= release_s + 0.2
        assert ev.outcome_guess == "unknown"
        assert not ev.ended_in_contact


@pytest.mark.realbags
def test_the_real_ati_pushes_are_found_without_the_filter_too() -> None:
    stamp, force = _ati()
    det = detect_pushes(stamp, force, PushConfig(smooth_s=0.0))
    assert [round(e.f_max_n, 2) for e in det.events] == [2.70, 5.58, 3.14, 4.75, 4.36]


# --- simulated pushes ------------------------------------------------------------------------------
#
# Twelve runs of the campaign with seed 5 (every study rock, uphill and flat). A rock that slides or
# tips is chaotic (README, known limits): MuJoCo 4.0.1 and 4.2.0 settle the rocks a few centimetres
# apart and their pushes differ (4.2.0 tips the 1.2 kg rock of run 3 off the tool: the noise-free
# force falls to 0.06 N for 80 ms, two contacts, two events). So these tests assert what holds for
# every trajectory, with margins measured under both releases (issue 12):
#
#   release  median |f_max / clean - 1|  filtered / raw   filtered nearer   events <= contacts
#            filtered      raw           (medians)        (of 12 runs)
#   4.0.1    0.89 %        2.6 %         0.34             11                 all 12
#   4.2.0    0.63 %        2.2 %         0.28             10                 all 12
#
# The filtered peak misses most on sharp breakaway peaks (which it lowers): at worst 3.8 % (4.0.1) and
# 5.5 % (4.2.0), on the 5.12 kg rock sliding on flat ground.
SIM_RUNS = range(12)


@dataclass(frozen=True)
class SimulatedPush:
    clean_n: float
    detection: PushDetection
    contacts: int
    moved: bool


@pytest.fixture(scope="module")
def simulated_pushes() -> list[SimulatedPush]:
    from workbench.sim import SimConfig
    from workbench.sim.experiment import simulate_experiment

    out = []
    for index in SIM_RUNS:
        run = simulate_experiment(SimConfig(), 5, index)
        w = run.wrench
        clean = np.linalg.norm(w.force_clean_n - w.force_clean_n[0], axis=1)
        out.append(SimulatedPush(float(clean.max()), detect_pushes(w.stamp_ns, w.force_n),
                                 _contacts(w.stamp_ns, clean), bool(run.truth["moved"])))
    return out


@pytest.mark.slow
def test_on_simulated_pushes_the_filtered_peak_is_nearer_the_clean_force_than_the_raw_peak(
        simulated_pushes: list[SimulatedPush]) -> None:
    filtered, raw = [], []
    for push in simulated_pushes:
        assert push.detection.f_max_n is not None
        filtered.append(abs(push.detection.f_max_n / push.clean_n - 1))
        raw.append(abs(max(e.f_max_raw_n for e in push.detection.events) / push.clean_n - 1))
    f, r = np.asarray(filtered), np.asarray(raw)
    assert np.median(f) < 0.02  # 0.6 to 0.9 %
    assert np.median(f) < 0.6 * np.median(r)  # 0.28 to 0.34
    assert np.count_nonzero(f < r) >= 2 * f.size // 3  # 10 or 11 of 12
    assert f.max() < 0.10  # a sharp breakaway peak is lowered by the filter: 3.8 to 5.5 %


@pytest.mark.slow
def test_every_simulated_push_is_found_once_per_contact_and_its_outcome_is_guessed(
        simulated_pushes: list[SimulatedPush]) -> None:
    for push in simulated_pushes:
        events = push.detection.events
        # a rock can slide or tip away from the tool and be caught again: never more events than
        # there are separate contacts in the noise-free force, and never none
        assert 1 <= len(events) <= push.contacts
        assert ("moved" if push.moved else "not_moved") in {e.outcome_guess for e in events}
        if not push.moved:  # held at the force limit: the contact cannot break, one push
            assert len(events) == 1
            assert events[0].outcome_guess == "not_moved"
    assert sum(not p.moved for p in simulated_pushes) >= 3  # the held case is exercised


def _contacts(stamp_ns: np.ndarray, force: np.ndarray, level: float = 0.5, gap_s: float = 0.05) -> int:
    """Contacts in a clean force trace: runs above ``level`` separated by at least ``gap_s``."""
    t = stamp_ns[force > level] / 1e9
    return 0 if t.size == 0 else 1 + int(np.count_nonzero(np.diff(t) > gap_s))
