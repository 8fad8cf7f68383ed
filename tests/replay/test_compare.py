"""The comparison metrics on synthetic traces with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.replay import ReplayParams, compare_forces


def _trace(t_ns: np.ndarray, onset_s: float, peak: float, plateau: float) -> np.ndarray:
    t = t_ns / 1e9
    f = np.where(t < onset_s, 0.0, np.minimum((t - onset_s) * 40.0, peak))
    f = np.where(t > onset_s + peak / 40.0 + 0.1, plateau, f)
    return np.column_stack([f, 0.1 * f])


def test_identical_traces_shifted_in_time_give_zero_error_and_the_shift() -> None:
    log_t = np.arange(0, 3_000_000_000, 2_000_000)
    sim_t = np.arange(0, 3_000_000_000, 1_000_000)
    log = _trace(log_t, 1.003, 8.0, 6.0)
    sim = _trace(sim_t, 1.0, 8.0, 6.0)
    c = compare_forces(log_t, log, sim_t, sim, 0, ReplayParams())
    assert c.lag_s == pytest.approx(0.003)
    assert c.nrmse_50ms < 1e-3
    assert c.plateau_error_n == pytest.approx(0.0, abs=1e-6)


def test_peak_and_plateau_errors_are_twin_minus_log() -> None:
    log_t = np.arange(0, 3_000_000_000, 2_000_000)
    sim_t = np.arange(0, 3_000_000_000, 1_000_000)
    c = compare_forces(log_t, _trace(log_t, 1.0, 8.0, 6.0), sim_t, _trace(sim_t, 1.0, 10.0, 5.0), 0,
                       ReplayParams())
    assert c.peak_error_n == pytest.approx(2.0, abs=0.05)
    assert c.plateau_error_n == pytest.approx(-1.0, abs=0.05)
    assert c.nrmse_50ms > 0.05
