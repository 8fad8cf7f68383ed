"""The replay use case and command on a small simulated campaign ingested into a store."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import workbench.app.replay as app_replay
from workbench.app.config import IngestConfig
from workbench.app.faults import SkippedRun
from workbench.app.ingest import ingest
from workbench.app.perception import PerceptionConfig
from workbench.app.replay import (
    CalibrationReport,
    Ensemble,
    ReplayResult,
    ReplaySetup,
    calibrate_runs,
    replay_key,
    replay_runs,
)
from workbench.app.simulate import simulate
from workbench.cli.cmd_replay import register
from workbench.cli.cmdline import Group
from workbench.cli.testing import CliRunner
from workbench.core import ConfigError
from workbench.replay import CalibrationResult, CalibrationStep, ReplayParams
from workbench.sim import SimConfig
from workbench.store import Store
from workbench.twin import PhysicsConfig


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("replay")
    bags = simulate(6, out / "bags", "ros2-mcap", 0, SimConfig(), 2)
    ingest(bags, out / "store", IngestConfig(), jobs=2, perception=PerceptionConfig())
    return out / "store"


@pytest.mark.slow
def test_truth_replays_agree_on_moved_and_are_stored(campaign: Path) -> None:
    ids = Store.open(campaign).run_ids()
    outcomes = replay_runs(campaign, ids, ReplayParams(), truth=True, jobs=2)
    assert [o.status for o in outcomes] == ["ok"] * len(ids)
    assert all(o.moved_sim == o.moved_log for o in outcomes)
    rows = Store.open(campaign).table("replays", scope_key=replay_key(ReplayParams(), True)).to_pylist()
    assert sorted(r["run_id"] for r in rows) == sorted(ids)
    assert {r["twin_source"] for r in rows} == {"truth"}
    traces = Store.open(campaign).table("replay_traces", scope_key=replay_key(ReplayParams(), True))
    assert traces.num_rows > 1000


@pytest.mark.slow
def test_cloud_twins_agree_on_moved(campaign: Path) -> None:
    # Every run whose cloud shows a target gets a twin that settles and replays (flat-bottomed hulls
    # used to chatter in place past the settle timeout); the smallest rock (6 x 7 x 10 cm, 0.5 kg) is
    # not segmented in some runs of the simulator's 200 x 170 camera: those report no target.
    outcomes = replay_runs(campaign, None, ReplayParams(), jobs=2)
    with_target = [o for o in outcomes if o.status != "no_target"]
    assert all(o.status == "ok" for o in with_target), [o.message for o in with_target]
    assert len(with_target) >= len(outcomes) - 1
    assert sum(o.moved_sim == o.moved_log for o in with_target) >= 0.9 * len(with_target)


@pytest.mark.slow
def test_a_run_without_a_target_gets_a_health_record_and_others_still_replay(campaign: Path) -> None:
    ids = Store.open(campaign).run_ids()
    other = dataclasses.replace(PerceptionConfig(), frames=dataclasses.replace(PerceptionConfig().frames,
                                                                               camera_pitch_rad=0.1))
    # features were never computed with this config: no perceived target for any run
    bad = replay_runs(campaign, ids[:1], ReplayParams(), perception=other)
    assert bad[0].status == "no_target"
    good = replay_runs(campaign, ids[1:2], ReplayParams(), truth=True)
    assert good[0].status == "ok"
    rows = Store.open(campaign).table("replays", [ids[0]], scope_key=replay_key(ReplayParams(), False))
    assert rows.column("status").to_pylist() == ["no_target"]
    assert "target" in rows.column("message").to_pylist()[0]


@pytest.mark.slow
def test_the_command_prints_one_json_object_per_run(campaign: Path) -> None:
    ids = Store.open(campaign).run_ids()[:2]
    app = Group()
    register(app)
    app.command("noop")(lambda: None)  # a second command keeps 'replay' a subcommand
    res = CliRunner().invoke(app, ["replay", *ids, "--store", str(campaign), "--truth", "--json"],
                             standalone_mode=False)
    assert res.exception is None, res.output
    assert res.return_value == 0
    objs = [json.loads(line) for line in res.stdout.splitlines() if line.startswith("{")]
    assert [o["run_id"] for o in objs] == ids
    for key in ("rmse_n", "nrmse_50ms", "peak_error_n", "plateau_error_n", "lag_s", "moved_log", "moved_sim"):
        assert key in objs[0]


@pytest.mark.slow
def test_an_ensemble_replay_stores_its_metrics_and_band_beside_the_single_twin(campaign: Path) -> None:
    store = Store.open(campaign)
    run = next(r.run_id for r in store.run_names() if "rock5" in r.name)  # 0.5 kg: about 0.6 s a twin
    ens = Ensemble(3, seed=7)
    first = replay_runs(campaign, [run], ReplayParams(), truth=True, ensemble=ens)[0]
    again = replay_runs(campaign, [run], ReplayParams(), truth=True, ensemble=ens, write=False)[0]
    assert first.status == "ok", first.message
    assert first.ensemble is not None
    assert again.ensemble is not None
    assert first.ensemble.band_coverage == again.ensemble.band_coverage  # deterministic for a seed
    key = replay_key(ReplayParams(), True, ens)
    assert key.startswith(replay_key(ReplayParams(), True) + "-ens3-7-")
    row = store.table("replays", [run], scope_key=key).to_pylist()[0]
    assert row["ensemble_k"] == 3
    assert row["ensemble_seed"] == 7
    assert 0.0 <= row["band_coverage"] <= 1.0
    assert row["band_width_n"] > 0
    assert row["p_moved"] == 1.0
    assert row["peak_crps_n"] >= 0
    assert row["plateau_crps_n"] >= 0
    assert row["nrmse_50ms"] == first.comparison.nrmse_50ms  # type: ignore[union-attr]
    traces = store.table("replay_traces", [run], scope_key=key)
    lo, mid, hi = (np.array(traces.column(c).to_pylist(), dtype=float)
                   for c in ("f_q05_n", "f_q50_n", "f_q95_n"))
    shared = ~np.isnan(lo)
    assert shared.sum() > 0.9 * traces.num_rows
    assert np.all(lo[shared] <= mid[shared])
    assert np.all(mid[shared] <= hi[shared])
    # a single twin's replay of the same run has no band
    single = replay_runs(campaign, [run], ReplayParams(), truth=True)[0]
    assert single.ensemble is None
    plain = store.table("replay_traces", [run], scope_key=replay_key(ReplayParams(), True))
    assert plain.column("f_q05_n").null_count == plain.num_rows
    assert store.table("replays", [run], scope_key=replay_key(ReplayParams(), True)).column(
        "ensemble_k").to_pylist() == [None]


@pytest.mark.slow
def test_cloud_twins_of_an_ensemble_start_within_the_perception_uncertainty(campaign: Path) -> None:
    store = Store.open(campaign)
    run = next(r.run_id for r in store.run_names() if "rock3" in r.name)  # 1.2 kg, seen by the camera
    out = replay_runs(campaign, [run], ReplayParams(), ensemble=Ensemble(2), write=False)[0]
    assert out.status == "ok", out.message
    assert out.ensemble is not None
    assert out.ensemble.k == 2
    assert out.ensemble.p_moved in (0.0, 0.5, 1.0)


def test_the_command_passes_the_ensemble_on(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[ReplaySetup] = []

    def run(store: Path, setup: ReplaySetup) -> ReplayResult:
        seen.append(setup)
        return ReplayResult(())

    monkeypatch.setattr(app_replay, "run_replay", run)
    app = Group()
    register(app)
    app.command("noop")(lambda: None)
    res = CliRunner().invoke(app, ["replay", "r1", "--truth", "--ensemble", "16", "--seed", "5", "--jobs",
                                   "2"], standalone_mode=False)
    assert res.exception is None, res.output
    assert (seen[0].ensemble, seen[0].seed, seen[0].jobs) == (16, 5, 2)
    bad = CliRunner().invoke(app, ["replay", "r1", "--ensemble", "1"], standalone_mode=False)
    assert bad.exception is not None  # at least 2 twins


def _calibration(tmp_path: Path) -> CalibrationReport:
    name = "physics.mu_static"
    params = ReplayParams().with_values({name: 0.35})
    steps = (CalibrationStep({name: 0.4}, 0.2), CalibrationStep({name: 0.35}, 0.1))
    result = CalibrationResult(params, (name,), 0.2, 0.1, steps, "minimize_scalar(bounded)", True)
    return CalibrationReport(result, tmp_path / "cal.toml", ("r1", "r2"), ("r3",), 0.3, float("nan"), (),
                             skipped=(SkippedRun("r4", "replay", "no run 'r4'"),))


@pytest.mark.parametrize("json_out", [False, True])
def test_the_command_prints_a_calibration(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                          json_out: bool) -> None:
    seen: list[ReplaySetup] = []

    def run(store: Path, setup: ReplaySetup) -> ReplayResult:
        seen.append(setup)
        return ReplayResult(calibration=_calibration(tmp_path))

    monkeypatch.setattr(app_replay, "run_replay", run)
    app = Group()
    register(app)
    app.command("noop")(lambda: None)
    res = CliRunner().invoke(app, ["replay", "r1", "r2", "--calibrate", "--param", "physics.mu_static",
                                   "--held-out", "r3", *(["--json"] if json_out else [])],
                             standalone_mode=False)
    assert res.exception is None, res.output
    assert res.return_value == 3  # a run was left out
    assert seen[0].calibrate
    assert seen[0].names == ("physics.mu_static",)
    assert seen[0].held_out == ("r3",)
    assert "SKIPPED r4 no run 'r4'" in res.stderr
    if json_out:
        doc = json.loads(res.stdout)
        assert doc["values"] == {"physics.mu_static": 0.35}
        assert doc["held_out_after"] is None
        assert doc["path"][1] == {"values": {"physics.mu_static": 0.35}, "objective": 0.1}
    else:
        assert res.stdout.splitlines()[0] == ("calibrated physics.mu_static = 0.35 "
                                              "(minimize_scalar(bounded), 2 evaluations)")
        assert "held-out mean nrmse_50ms (cloud twins): 0.3000 -> nan" in res.stdout


def test_the_command_leaves_errors_to_the_one_boundary(tmp_path: Path) -> None:
    # no error handling of its own: the error (and its exit code) reaches workbench.cli.main's boundary
    app = Group()
    register(app)
    app.command("noop")(lambda: None)
    res = CliRunner().invoke(app, ["replay", "run0", "--store", str(tmp_path), "--params",
                                   str(tmp_path / "missing.toml")], standalone_mode=False)
    assert isinstance(res.exception, ConfigError)
    assert "missing.toml: config file not found" in str(res.exception)


@pytest.mark.slow
@pytest.mark.timeout(1800)  # 25 evaluations of 8 twins: about 3 min on a quiet machine, 10+ at load 14
def test_friction_calibrated_on_true_geometry_lowers_the_error_of_held_out_cloud_twins(
        tmp_path_factory: pytest.TempPathFactory) -> None:
    out = tmp_path_factory.mktemp("slippery")
    cfg = SimConfig(physics=PhysicsConfig(mu_static=0.3, mu_kinetic=0.225))  # the twin assumes 0.4
    bags = simulate(12, out / "bags", "ros2-mcap", 3, cfg, 2)
    ingest(bags, out / "store", IngestConfig(), jobs=2, perception=PerceptionConfig())
    by_run = {Path(str(r["source_path"])).name: str(r["run_id"])
              for r in Store.open(out / "store").query("SELECT run_id, source_path FROM runs").to_pylist()}
    ids = [by_run[b.name] for b in bags]
    rep = calibrate_runs(out / "store", ids[:8], ReplayParams(), ["physics.mu_static"],
                         out / "calibrated.toml", held_out=ids[8:], truth=True, held_out_truth=False, jobs=2,
                         xtol=0.002, max_evaluations=25)
    assert rep.held_out_source == "cloud"
    assert rep.result.objective < rep.result.initial_objective
    assert rep.result.params.physics.mu_static < 0.4  # towards the true 0.3 (see issue 8's note)
    assert rep.held_out_after < rep.held_out_before
    assert f"mu_static = {rep.result.params.physics.mu_static!r}\n" in (out / "calibrated.toml").read_text()


@pytest.mark.slow
def test_a_likelihood_calibration_gives_a_posterior_and_a_file_to_draw_ensembles_from(
        campaign: Path, tmp_path: Path) -> None:
    from workbench.app.calibrate import calibrate_by_likelihood
    from workbench.replay import NOMINAL_PRIORS, load_params, load_priors

    ids = Store.open(campaign).run_ids()
    out = tmp_path / "cal.toml"
    # Two twins per run and a coarse search (7 values, one halving): the mechanics, not the precision
    # (issue 17's note has the 5 % recoveries of 0.35, 0.45 and 0.55 with 8 twins over 14 runs).
    rep = calibrate_by_likelihood(campaign, ids[:4], ReplayParams(), ["physics.mu_static"], out,
                                  held_out=ids[4:], truth=True, jobs=2, k=2, resolution=0.5)
    post = rep.posterior
    lo, hi = post.interval["physics.mu_static"]
    assert lo < post.mean["physics.mu_static"] < hi
    assert 0.25 < post.mean["physics.mu_static"] < 0.6  # the campaign's friction is 0.4
    assert 9 <= len(post.path) <= 11  # 7 coarse values, then 2 to 4 about the best
    assert post.runs == tuple(ids[:4])
    assert rep.held_out_runs == tuple(ids[4:])
    assert rep.held_out_nominal is not None
    assert rep.held_out_calibrated is not None
    assert rep.held_out_calibrated.n == 2
    assert load_params(out).physics.mu_static == pytest.approx(post.mean["physics.mu_static"])
    assert load_priors(out).mu_sigma > NOMINAL_PRIORS.mu_sigma  # the posterior's spread added
    assert "posterior mean" in out.read_text()


@pytest.mark.parametrize("json_out", [False, True])
def test_the_command_prints_a_posterior(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                        json_out: bool) -> None:
    from workbench.app.calibrate import LikelihoodCalibration, held_out_score
    from workbench.replay import NOMINAL_PRIORS, Posterior, RunLikelihood

    name = "physics.mu_static"
    post = Posterior((name,), {name: 0.452}, {name: 0.011}, {name: 0.024}, {name: (0.431, 0.474)},
                     {name: 0.45}, ReplayParams().with_values({name: 0.452}), "ensemble likelihood", 8, 0, (),
                     ("r1", "r2"), {})
    run = RunLikelihood("r3", -3.0, -2.5, -0.5, 8, 0.875, True, 12.0, 9.0)
    rep = LikelihoodCalibration(post, tmp_path / "cal.toml", NOMINAL_PRIORS, ("r1", "r2"), ("r3",),
                                held_out_score([run]), held_out_score([run]), "truth")
    seen: list[ReplaySetup] = []

    def run_replay(store: Path, setup: ReplaySetup) -> ReplayResult:
        seen.append(setup)
        return ReplayResult(likelihood=rep)

    monkeypatch.setattr(app_replay, "run_replay", run_replay)
    app = Group()
    register(app)
    app.command("noop")(lambda: None)
    flags = ["--calibrate", "--ensemble", "8", *(["--json"] if json_out else [])]
    res = CliRunner().invoke(app, ["replay", *flags], standalone_mode=False)
    assert res.exception is None, res.output
    assert res.return_value == 0
    assert (seen[0].objective, seen[0].ensemble) == ("likelihood", 8)
    if json_out:
        doc = json.loads(res.stdout)
        assert doc["posterior"][name] == {"mean": 0.452, "sd": 0.011, "sd_log": 0.024,
                                          "interval_95": [0.431, 0.474], "mode": 0.45}
        assert doc["held_out_calibrated"]["p_moved_right_side"] == 1
    else:
        assert res.stdout.splitlines()[0] == ("physics.mu_static: posterior mean 0.452 (sd 0.011), 95 % "
                                              "interval [0.431, 0.474], mode 0.45")
        assert "held-out (1 runs, truth twins), nominal: mean log-likelihood -3.00 per run" in res.stdout
