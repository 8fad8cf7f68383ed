"""One run's failure is that run's warning, in every stage (issue 13).

In each test one run of a small store is made to fail (the push detector, a feature kernel, the
scorer, a report section or the twin raises for that run only) and the stage must finish for the
others, name the failed run with the reason, and the command must exit 3 with a ``SKIPPED`` line.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "analysis"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from factories import make_clouds, write_bag
from pushdata import linear_campaign, store_campaign

import workbench.app.frames as frames
import workbench.app.model as app_model
import workbench.app.push as app_push
import workbench.app.replay as app_replay
import workbench.app.report as app_report
from workbench.analysis import load_model
from workbench.app.faults import RUN_FAULTS, fault_reason
from workbench.app.model import fit_model, make_dataset, predict
from workbench.app.perception import PerceptionConfig, compute_features
from workbench.app.push import compute_push_events
from workbench.app.replay import replay_runs
from workbench.app.report import make_report
from workbench.cli.main import main
from workbench.core import FeatureError, StoreError
from workbench.replay import ReplayOutcome, ReplayParams
from workbench.store import Store

BAD = "run0004"


def _store(root: Path, n_runs: int = 12) -> tuple[Path, list[str]]:
    campaign = linear_campaign(n_runs, 3, seed=13, noise_n=0.5)
    _s, ids = store_campaign(root, campaign, wrench=True)
    return root, ids


def _fail_detection_for(monkeypatch: pytest.MonkeyPatch, run_id: str) -> None:
    """The push detector raises an IndexError on ``run_id``'s force stream (as issue 13's did)."""
    real = app_push.detect_run_pushes

    def detect(wrench: pa.Table, config: Any) -> Any:
        if wrench.num_rows and wrench.column("run_id")[0].as_py() == run_id:
            raise IndexError("index 812 is out of bounds for axis 0 with size 812")
        return real(wrench, config)

    monkeypatch.setattr(app_push, "detect_run_pushes", detect)


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    """Run ``workbench argv`` in-process through the CLI's one exit-status boundary."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(list(argv))
    out = capsys.readouterr()
    return int(exc.value.code or 0), out.out, out.err


def _skipped_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("SKIPPED ")]


# ------------------------------------------------------------------------------------------ faults


def test_a_per_run_fault_is_named_by_type_unless_it_is_a_workbench_error() -> None:
    assert fault_reason(IndexError("index 3 is out of bounds")) == "IndexError: index 3 is out of bounds"
    assert fault_reason(np.linalg.LinAlgError("Singular\nmatrix")) == "LinAlgError: Singular matrix"
    assert fault_reason(FeatureError("no points left")) == "no points left"
    assert issubclass(FloatingPointError, RUN_FAULTS)
    assert not issubclass(KeyboardInterrupt, RUN_FAULTS)
    assert not issubclass(MemoryError, RUN_FAULTS)


# -------------------------------------------------------------------------------------- push events


def test_push_detection_failing_on_one_run_is_that_runs_failed_result(tmp_path: Path, monkeypatch) -> None:
    root, ids = _store(tmp_path / "s", 6)
    _fail_detection_for(monkeypatch, BAD)
    res = {r.run_id: r for r in compute_push_events(root)}
    assert res[BAD].status == "failed"
    assert res[BAD].reason.startswith("IndexError: index 812")
    assert "push detection failed: IndexError" in res[BAD].warnings[0]
    assert all(res[r].status == "computed" and res[r].n_events == 1 for r in ids if r != BAD)
    assert not Store.open(root).has_run(BAD, res[BAD].config_hash)  # nothing stored: retried next time
    again = {r.run_id: r.status for r in compute_push_events(root)}
    assert again[BAD] == "failed"
    assert {again[r] for r in ids if r != BAD} == {"exists"}


def test_an_unknown_run_id_is_still_an_error_not_a_skip(tmp_path: Path) -> None:
    root, _ids = _store(tmp_path / "s", 2)
    with pytest.raises(StoreError):
        compute_push_events(root, run_ids=["nope"])


def test_push_events_command_prints_skipped_and_exits_3(tmp_path: Path, monkeypatch, capsys) -> None:
    root, _ids = _store(tmp_path / "s", 4)
    _fail_detection_for(monkeypatch, "run0002")
    code, stdout, stderr = _run(capsys, "push-events", "--store", str(root))
    assert code == 3, stdout + stderr
    assert _skipped_lines(stderr) == ["SKIPPED run0002 IndexError: index 812 is out of bounds for axis 0 "
                                          "with size 812"]
    code, stdout, stderr = _run(capsys, "push-events", "--store", str(root), "--json")
    assert code == 3
    doc = json.loads(stdout)
    assert [r["status"] for r in doc] == ["exists", "exists", "failed", "exists"]
    assert doc[2]["reason"].startswith("IndexError")


def test_push_events_exits_1_when_every_run_failed(tmp_path: Path, monkeypatch, capsys) -> None:
    root, _ids = _store(tmp_path / "s", 1)
    _fail_detection_for(monkeypatch, "run0000")
    code, _out, _err = _run(capsys, "push-events", "--store", str(root))
    assert code == 1


def test_push_events_in_a_subprocess_exits_3(tmp_path: Path) -> None:
    root, _ids = _store(tmp_path / "s", 3)
    script = textwrap.dedent(f"""
        import sys
        import workbench.app.push as p
        real = p.detect_run_pushes
        def detect(wrench, config):
            if wrench.column("run_id")[0].as_py() == "run0001":
                raise FloatingPointError("overflow encountered in square")
            return real(wrench, config)
        p.detect_run_pushes = detect
        from workbench.cli.main import main
        main(["push-events", "--store", {str(root)!r}])
    """)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300,
                         check=False)
    assert res.returncode == 3, res.stdout + res.stderr
    assert "SKIPPED run0001 FloatingPointError: overflow encountered in square" in res.stderr
    assert "run0002" in res.stdout


# ----------------------------------------------------------------------------------------- features


@pytest.fixture(scope="module")
def bag_store(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[str]]:
    """Three real bags (clouds of 200, 300 and 400 points) ingested without features."""
    from workbench.app.config import IngestConfig
    from workbench.app.ingest import ingest

    folder = tmp_path_factory.mktemp("bags")
    bags = [write_bag(folder / f"run{n}.mcap", "mcap-ros2", make_clouds(2, n, seed=n), [])
            for n in (200, 300, 400)]
    root = folder / "store"
    results = ingest(bags, root, IngestConfig(), perception=None)
    return root, [str(r.run_id) for r in results]


def _fail_kernel_on(monkeypatch: pytest.MonkeyPatch, n_points: int) -> None:
    real = frames.compute_frame_features

    def kernel(xyz: np.ndarray, *args: Any, **kwargs: Any) -> Any:
        if len(xyz) == n_points:
            raise np.linalg.LinAlgError("Singular matrix")
        return real(xyz, *args, **kwargs)

    monkeypatch.setattr(frames, "compute_frame_features", kernel)  # the frame source's kernel call


def test_a_feature_kernel_failing_on_one_run_fails_that_run_only(bag_store, monkeypatch) -> None:
    root, ids = bag_store
    _fail_kernel_on(monkeypatch, 300)
    res = {r.run_id: r for r in compute_features(root, PerceptionConfig(), force=True)}
    assert [res[r].status for r in ids] == ["computed", "failed", "computed"]
    assert res[ids[1]].message == "LinAlgError: Singular matrix"
    assert not Store.open(root).has_run(ids[1], PerceptionConfig().key)
    assert res[ids[0]].n_frames == res[ids[2]].n_frames == 2


def test_features_command_prints_skipped_and_exits_3(bag_store, monkeypatch, capsys) -> None:
    root, ids = bag_store
    _fail_kernel_on(monkeypatch, 400)
    code, stdout, stderr = _run(capsys, "features", "--store", str(root), "--force")
    assert code == 3, stdout + stderr
    assert _skipped_lines(stderr) == [f"SKIPPED {ids[2]} LinAlgError: Singular matrix"]


# ---------------------------------------------------------------------------------- dataset and fit


def test_the_dataset_leaves_out_the_run_whose_push_detection_failed(tmp_path: Path, monkeypatch,
                                                                    capsys) -> None:
    root, ids = _store(tmp_path / "s")
    _fail_detection_for(monkeypatch, BAD)
    ds = make_dataset(root)
    assert ds.run_ids == tuple(r for r in ids if r != BAD)
    assert ds.dropped["failed"] == (BAD,)
    assert ds.dropped["push_not_computed"] == ()
    assert ds.skipped[BAD].startswith("push detection failed: IndexError")
    code, stdout, stderr = _run(capsys, "dataset", "--store", str(root), "--json")
    assert code == 3, stdout + stderr
    doc = json.loads(stdout)
    assert doc["n_runs"] == len(ids) - 1
    assert doc["skipped"] == [{"run_id": BAD, "stage": "dataset", "reason": ds.skipped[BAD]}]
    assert _skipped_lines(stderr) == [f"SKIPPED {BAD} {ds.skipped[BAD]}"]


def test_the_fit_goes_on_without_the_failed_run_and_the_model_file_names_it(tmp_path: Path,
                                                                            monkeypatch, capsys) -> None:
    root, ids = _store(tmp_path / "s")
    _fail_detection_for(monkeypatch, BAD)
    res = fit_model(root, out=tmp_path / "m.pkl")
    assert BAD not in res.model.run_ids
    assert len(res.model.run_ids) == len(ids) - 1
    assert [(s.run_id, s.stage) for s in res.skipped] == [(BAD, "fit")]
    loaded = load_model(tmp_path / "m.pkl")
    assert loaded.skipped_runs == {BAD: res.dataset.skipped[BAD]}
    meta = json.loads((tmp_path / "m.pkl.json").read_text())
    assert meta["skipped_runs"][BAD].startswith("push detection failed: IndexError")
    assert meta["metrics"]["dropped_runs"]["failed"] == [BAD]
    code, stdout, stderr = _run(capsys, "fit", "--store", str(root), "--out", str(tmp_path / "m2.pkl"))
    assert code == 3, stdout + stderr
    assert _skipped_lines(stderr) == [f"SKIPPED {BAD} {res.dataset.skipped[BAD]}"]
    assert "written to" in stdout


def test_a_fit_with_nothing_failed_exits_0_and_records_no_skipped_runs(tmp_path: Path, capsys) -> None:
    root, _ids = _store(tmp_path / "s", 6)
    code, stdout, stderr = _run(capsys, "fit", "--store", str(root), "--out", str(tmp_path / "m.pkl"))
    assert code == 0, stdout + stderr
    assert not _skipped_lines(stderr)
    assert load_model(tmp_path / "m.pkl").skipped_runs == {}


# ------------------------------------------------------------------------------------------ predict


@pytest.fixture
def fitted(tmp_path: Path) -> tuple[Path, list[str], Path]:
    root, ids = _store(tmp_path / "s", 8)
    fit_model(root, out=tmp_path / "m.pkl")
    return root, ids, tmp_path / "m.pkl"


def test_scoring_failing_on_one_run_skips_it_and_scores_the_others(fitted, monkeypatch, capsys) -> None:
    root, ids, model = fitted
    real = app_model.predict_frames

    def scorer(m: Any, frames: pa.Table, **kw: Any) -> pa.Table:
        if frames.column("run_id")[0].as_py() == ids[1]:
            raise FloatingPointError("invalid value encountered in divide")
        return real(m, frames, **kw)

    monkeypatch.setattr(app_model, "predict_frames", scorer)
    res = predict(root, model, run_ids=ids[:3])
    assert res.run_ids == (ids[0], ids[2])
    assert [(s.run_id, s.stage, s.reason) for s in res.skipped] == [
        (ids[1], "predict", "FloatingPointError: invalid value encountered in divide")]
    assert set(res.table.column("run_id").to_pylist()) == {ids[0], ids[2]}
    stored = Store.open(root).query("SELECT DISTINCT run_id FROM predictions ORDER BY 1").to_pylist()
    assert [r["run_id"] for r in stored] == [ids[0], ids[2]]
    code, stdout, stderr = _run(capsys, "predict", "--store", str(root), "--model", str(model), "--runs",
                                ",".join(ids[:3]), "--json")
    assert code == 3, stdout + stderr
    doc = json.loads(stdout)
    assert doc["skipped"][0]["run_id"] == ids[1]
    assert {p["run_id"] for p in doc["predictions"]} == {ids[0], ids[2]}


# ------------------------------------------------------------------------------------------- report


def test_the_report_lists_the_run_the_fit_left_out_and_why(tmp_path: Path, monkeypatch) -> None:
    root, _ids = _store(tmp_path / "s")
    _fail_detection_for(monkeypatch, BAD)
    fit_model(root, out=tmp_path / "m.pkl")
    res = make_report(root, tmp_path / "rep", model_path=tmp_path / "m.pkl", fmt="html")
    assert [(s.run_id, s.stage) for s in res.skipped] == [(BAD, "fit")]
    assert res.skipped[0].reason.startswith("push detection failed: IndexError")
    html = (tmp_path / "rep" / "report.html").read_text()
    assert 'id="skipped"' in html
    assert BAD in html
    assert "push detection failed: IndexError" in html
    assert BAD in (tmp_path / "rep" / "data" / "skipped_runs.csv").read_text()
    quality = res.context.section("quality")
    assert quality.missing is None  # the model section is built from the other runs


def test_the_report_without_a_model_lists_runs_lacking_push_events(tmp_path: Path, monkeypatch,
                                                                   capsys) -> None:
    root, _ids = _store(tmp_path / "s", 6)
    _fail_detection_for(monkeypatch, BAD)
    compute_push_events(root)
    res = make_report(root, tmp_path / "rep", fmt="html")
    assert [(s.run_id, s.stage) for s in res.skipped] == [(BAD, "push_events")]
    assert "no push events under push config" in res.skipped[0].reason
    code, stdout, stderr = _run(capsys, "report", "--store", str(root), "--out", str(tmp_path / "rep2"),
                                "--format", "html")
    assert code == 3, stdout + stderr
    assert _skipped_lines(stderr)[0].startswith(f"SKIPPED {BAD} no push events")
    assert (tmp_path / "rep2" / "report.html").is_file()


def test_a_report_section_failing_on_one_run_draws_the_others(tmp_path: Path, monkeypatch) -> None:
    root, ids = _store(tmp_path / "s", 4)
    compute_push_events(root)
    real = app_report._run_trace

    def trace(env: Any, run: str, *args: Any) -> Any:
        if run == ids[2]:
            raise ValueError("cannot convert float NaN to integer")
        return real(env, run, *args)

    monkeypatch.setattr(app_report, "_run_trace", trace)
    res = make_report(root, tmp_path / "rep", fmt="html")
    traces = res.context.section("traces")
    assert traces.missing is None
    assert set(traces.table("traces").column("run_id")) == {ids[0], ids[1], ids[3]}
    assert [(s.run_id, s.stage, s.reason) for s in res.skipped] == [
        (ids[2], "report", "force trace: ValueError: cannot convert float NaN to integer")]


def test_a_figure_that_cannot_be_drawn_costs_its_figures_not_the_report(tmp_path: Path, monkeypatch) -> None:
    import workbench.report.render as render

    root, _ids = _store(tmp_path / "s", 4)
    compute_push_events(root)
    real = render.section_figures

    def figures(section: Any) -> Any:
        if section.key == "traces":
            raise IndexError("list index out of range")
        return real(section)

    monkeypatch.setattr(render, "section_figures", figures)
    res = make_report(root, tmp_path / "rep", fmt="both")
    assert res.files.pdf is not None
    html = (tmp_path / "rep" / "report.html").read_text()
    assert "could not be drawn (IndexError: list index out of range)" in html


# ------------------------------------------------------------------------------------------- replay


def test_a_replay_failing_on_one_run_is_a_failed_outcome_and_the_others_go_on(tmp_path: Path,
                                                                             monkeypatch, capsys) -> None:
    root, ids = _store(tmp_path / "s", 3)

    def replay(case: Any, params: Any) -> ReplayOutcome:
        if case.run_id == ids[1]:
            raise np.linalg.LinAlgError("Matrix is not positive definite")
        return ReplayOutcome(case.run_id, case.source, "ok", "")

    monkeypatch.setattr(app_replay, "replay_case", replay)
    outcomes = replay_runs(root, None, ReplayParams())
    assert [o.status for o in outcomes] == ["ok", "failed", "ok"]
    assert outcomes[1].message == "LinAlgError: Matrix is not positive definite"
    rows = Store.open(root).query("SELECT run_id, status FROM replays ORDER BY run_id").to_pylist()
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"]
    code, stdout, stderr = _run(capsys, "replay", *ids, "--store", str(root))
    assert code == 3, stdout + stderr
    assert _skipped_lines(stderr) == [f"SKIPPED {ids[1]} failed: LinAlgError: Matrix is not positive "
                                          "definite"]
    report = make_report(root, tmp_path / "rep", fmt="html")
    assert (ids[1], "replay") in [(s.run_id, s.stage) for s in report.skipped]
