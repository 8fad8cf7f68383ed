"""The ensemble likelihood and the posterior search (fast: the twins are replaced by known curves)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from workbench.core import ConfigError
from workbench.replay import (
    NOMINAL_PRIORS,
    PushLog,
    ReplayCase,
    ReplayParams,
    RunLikelihood,
    calibrate_likelihood,
    load_params,
    load_priors,
    write_params,
)
from workbench.replay.likelihood import kde_loglik, outcome_loglik, synthetic_loglik


def test_synthetic_loglik_is_the_gaussian_of_the_members_mean_and_spread() -> None:
    rng = np.random.default_rng(0)
    sim = rng.normal([10.0, 6.0], [1.0, 0.5], size=(16, 2))
    mean, cov = sim.mean(axis=0), np.cov(sim, rowvar=False) + 0.25 * np.eye(2)
    y = np.array([11.0, 5.5])
    d = y - mean
    want = -0.5 * (d @ np.linalg.solve(cov, d) + math.log(np.linalg.det(2 * math.pi * cov)))
    assert synthetic_loglik(sim, y, floor_n=0.5) == pytest.approx(want, rel=1e-12)
    # The log at the members' mean scores higher than one 3 N off; a collapsed ensemble is scored
    # against the floor, not against zero spread.
    assert synthetic_loglik(sim, mean) > synthetic_loglik(sim, mean + 3.0)
    collapsed = np.tile([10.0, 6.0], (8, 1))
    assert math.isfinite(synthetic_loglik(collapsed, [10.2, 6.0], floor_n=0.5))


def test_the_kernel_density_keeps_an_ensembles_two_modes_apart() -> None:
    # Most twins hold at the 20 N cap, two tip over with 11 N plateaus: a log at the cap is likely
    # under the density (the share of twins there), unlikely under one Gaussian of them all.
    twins = np.array([[20.0, 20.0]] * 5 + [[20.0, 10.8], [20.0, 11.1]])
    log = [20.0, 19.9]
    at_cap = kde_loglik(twins[:5], log)
    assert kde_loglik(twins, log) == pytest.approx(at_cap + math.log(5 / 7), abs=0.05)
    assert synthetic_loglik(twins, log) < kde_loglik(twins, log) - 1.5
    # One member: a Gaussian of the floor's width about it.
    assert kde_loglik([[10.0, 8.0]], [10.5, 8.0], floor_n=0.5) == pytest.approx(
        -0.5 * (1.0 + 2 * math.log(2 * math.pi * 0.25)))


def test_outcome_loglik_never_says_impossible() -> None:
    assert outcome_loglik([True] * 8, True) == pytest.approx(math.log(8.5 / 9))
    assert outcome_loglik([True] * 8, False) == pytest.approx(math.log(0.5 / 9))
    assert outcome_loglik([True, False], None) == 0.0


def _cases(n: int) -> list[ReplayCase]:
    log = PushLog(wrench_ns=np.zeros(0, dtype=np.int64), force_n=np.zeros((0, 3)))
    return [ReplayCase(f"run{i}", "truth", log) for i in range(n)]


class _Curve:
    """Stands in for the twins: each run's log-likelihood is a Gaussian in log(mu) about ``true``
    (width ``width`` per run), so the campaign's posterior is known in closed form."""

    def __init__(self, true: float, width: float, fail: Sequence[str] = ()) -> None:
        self.true, self.width, self.fail, self.calls = true, width, set(fail), 0

    def __call__(self, cases: Sequence[ReplayCase],
                 sets: Sequence[ReplayParams]) -> list[list[RunLikelihood]]:
        out = []
        for p in sets:
            self.calls += 1
            z = (math.log(p.physics.mu_static) - math.log(self.true)) / self.width
            rows = []
            for c in cases:
                ll = float("nan") if c.run_id in self.fail else -0.5 * z * z
                rows.append(RunLikelihood(c.run_id, ll, ll, 0.0, 8, 0.5, True, 10.0, 8.0))
            out.append(rows)
        return out


@pytest.mark.parametrize("true", [0.35, 0.45, 0.55])
def test_the_posterior_of_a_known_likelihood_is_found(true: float) -> None:
    n, width = 16, 0.2
    curve = _Curve(true, width)
    post = calibrate_likelihood(_cases(n), ReplayParams(), ["physics.mu_static"], evaluate=curve)
    sd_log = width / math.sqrt(n)  # n runs of the same Gaussian in log(mu)
    assert post.mode["physics.mu_static"] == pytest.approx(true, rel=0.01)
    assert post.sd_log["physics.mu_static"] == pytest.approx(sd_log, rel=0.1)
    lo, hi = post.interval["physics.mu_static"]
    assert lo == pytest.approx(true * math.exp(-1.96 * sd_log), rel=0.01)
    assert hi == pytest.approx(true * math.exp(1.96 * sd_log), rel=0.01)
    # The lognormal posterior's mean, and the parameter set written at it (kinetic in proportion).
    assert post.mean["physics.mu_static"] == pytest.approx(true * math.exp(sd_log**2 / 2), rel=0.01)
    p = post.params.physics
    assert p.mu_kinetic / p.mu_static == pytest.approx(0.75)
    # A coarse grid of 7, then two to four new points per halving (five halvings to 2 %): far fewer
    # than the 170 of a uniform 2 % grid over the bounds.
    assert len(post.path) == curve.calls <= 7 + 4 * 5
    # Drawing from the calibrated posterior widens the friction spread by the posterior's sd.
    assert post.priors_after(NOMINAL_PRIORS).mu_sigma == pytest.approx(math.hypot(0.12, sd_log), rel=0.02)


def test_a_run_that_never_replays_is_left_out_and_named() -> None:
    post = calibrate_likelihood(_cases(4), ReplayParams(), ["physics.mu_static"],
                                evaluate=_Curve(0.45, 0.2, fail=["run2"]))
    assert post.runs == ("run0", "run1", "run3")
    assert set(post.left_out) == {"run2"}
    assert post.mode["physics.mu_static"] == pytest.approx(0.45, rel=0.01)


def test_two_parameters_get_a_laplace_posterior() -> None:
    class Bowl:
        def __call__(self, cases: Sequence[ReplayCase], sets: Sequence[ReplayParams]
                     ) -> list[list[RunLikelihood]]:
            out = []
            for p in sets:
                a = (math.log(p.physics.mu_static) - math.log(0.5)) / 0.05
                b = (math.log(p.mass_scale) - math.log(1.2)) / 0.1
                ll = -0.5 * (a * a + b * b)
                out.append([RunLikelihood(c.run_id, ll, ll, 0.0, 8, 0.5, True, 1.0, 1.0) for c in cases])
            return out

    post = calibrate_likelihood(_cases(1), ReplayParams(), ["physics.mu_static", "mass_scale"],
                                evaluate=Bowl(), resolution=0.05)
    assert post.mode["physics.mu_static"] == pytest.approx(0.5, rel=0.02)
    assert post.mode["mass_scale"] == pytest.approx(1.2, rel=0.02)
    assert post.sd_log["physics.mu_static"] == pytest.approx(0.05, rel=0.15)
    assert post.sd_log["mass_scale"] == pytest.approx(0.1, rel=0.15)


def test_bad_requests_are_config_errors() -> None:
    with pytest.raises(ConfigError, match="at least one run"):
        calibrate_likelihood([], ReplayParams(), ["physics.mu_static"], evaluate=_Curve(0.4, 0.2))
    with pytest.raises(ConfigError, match="at least 2 twins"):
        calibrate_likelihood(_cases(2), ReplayParams(), ["physics.mu_static"], k=1, evaluate=_Curve(0.4, 0.2))


def test_the_calibrated_file_carries_the_ensemble_priors(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import dataclasses

    priors = dataclasses.replace(NOMINAL_PRIORS, mu_sigma=0.13, mass_sigma=0.2)
    path = write_params(ReplayParams(), tmp_path / "p.toml", comment="x", priors=priors)
    assert load_priors(path) == priors
    assert load_params(path) == ReplayParams()
    assert load_priors(None) == NOMINAL_PRIORS
    assert load_priors(write_params(ReplayParams(), tmp_path / "q.toml")) == NOMINAL_PRIORS
    (tmp_path / "bad.toml").write_text("[replay.ensemble]\nmu_sigma = -1\n")
    with pytest.raises(ConfigError, match="mu_sigma"):
        load_priors(tmp_path / "bad.toml")
