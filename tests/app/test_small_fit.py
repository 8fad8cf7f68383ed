"""Issue #15 item 6: fitting a 6-run campaign prints a warning and finite metrics.

Before the fix the grouped CV printed ``R2 -603297143208673619485489364992.000`` (a fold of one run:
its frames share one f_max, and R2 divided by the rounding residue of their spread) without a word
about six runs being far too few for six features. Now every command runs as a person would run
it, in a subprocess: the fit warns on standard error, one line each, every metric is a finite
number or ``null`` with its reason, nothing prints a raw ``RuntimeWarning``, and the predictions
are of the size the simulator's physics says each rock needs.
"""

from __future__ import annotations

import json
import math
import re
import statistics
import subprocess
import sys
from pathlib import Path

import pytest

METRICS = ("r2", "mae", "rmse", "coverage_68", "coverage_95", "accuracy", "f1")
RAW = re.compile(r"RuntimeWarning|overflow|Traceback|FitWarning")


def _workbench(*args: str) -> subprocess.CompletedProcess[str]:
    res = subprocess.run([sys.executable, "-m", "workbench", *args], capture_output=True, text=True,
                         timeout=300, check=False)
    assert res.returncode == 0, f"workbench {' '.join(args)}:\n{res.stdout}\n{res.stderr}"
    assert not RAW.search(res.stdout + res.stderr), res.stdout + res.stderr
    return res


@pytest.fixture(scope="module")
def six_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A simulated 6-run campaign (one run per rock of the study) ingested and labelled from the names."""
    root = tmp_path_factory.mktemp("small_fit")
    bags, store = root / "bags", root / "store"
    _workbench("simulate", "--runs", "6", "--out", str(bags), "--seed", "0", "--jobs", "2")
    _workbench("ingest", str(bags), "--store", str(store), "--jobs", "2")
    _workbench("label", "from-names", "--pattern", "sim_{terrain}_{rock}_run{n}", "--store", str(store))
    return root, store


def _assert_readable(metrics: dict[str, object], reasons: dict[str, str], where: str) -> None:
    for key in METRICS:
        value = metrics[key]
        if value is None:
            assert reasons.get(key), f"{where}: {key} is null without a reason"
        else:
            assert isinstance(value, float), f"{where}: {key} = {value!r}"
            assert math.isfinite(value), f"{where}: {key} = {value!r}"
            assert abs(value) < 1e3, f"{where}: {key} = {value!r}"


@pytest.mark.slow
def test_a_six_run_fit_prints_a_warning_and_finite_metrics(six_runs: tuple[Path, Path]) -> None:
    root, store = six_runs
    text = _workbench("fit", "--store", str(store), "--out", str(root / "m.pkl"))
    lines = text.stderr.splitlines()
    assert lines, "no warning"
    assert all(line.startswith("warning: ") for line in lines), lines
    assert lines[0].startswith("warning: too few runs for the features: 6 runs")
    for line in text.stdout.splitlines():
        if "split:" in line or "CV" in line or "out-of-fold" in line:  # the metric lines
            numbers = [float(n) for n in re.findall(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?", line)]
            assert all(abs(n) < 1e4 for n in numbers), line

    res = _workbench("fit", "--store", str(store), "--out", str(root / "m.pkl"), "--json")
    doc = json.loads(res.stdout)
    assert res.stderr.splitlines() == [f"warning: {w}" for w in doc["warnings"]]
    assert doc["adequacy"]["enough"] is False
    assert doc["adequacy"]["n_runs"] == 6
    _assert_readable(doc, doc["unavailable"], "headline")
    for kind, split in doc["splits"].items():
        _assert_readable(split, split["unavailable"], f"{kind} split")
    cv = doc["cv"]
    _assert_readable(cv["mean"], cv["unavailable"], "cv mean")
    _assert_readable(cv["pooled"], cv["pooled_unavailable"], "cv pooled")
    for i, fold in enumerate(cv["folds"]):
        _assert_readable(fold, fold["unavailable"], f"cv fold {i}")
    assert all(math.isfinite(c["coef"]) for c in doc["coefficients"].values())


@pytest.mark.slow
def test_the_six_run_model_predicts_forces_of_the_size_each_rock_needs(six_runs: tuple[Path, Path]) -> None:
    root, store = six_runs
    model = root / "m.pkl"
    if not model.is_file():
        _workbench("fit", "--store", str(store), "--out", str(model))
    runs = json.loads(_workbench("query", "SELECT run_id, source_path FROM runs", "--store", str(store),
                                 "--format", "json").stdout)
    res = _workbench("predict", "--store", str(store), "--model", str(model), "--json", "--runs",
                     ",".join(r["run_id"] for r in runs))
    assert "too few runs for the features" in res.stderr  # the model file remembers
    by_run: dict[str, list[float]] = {}
    for row in json.loads(res.stdout)["predictions"]:
        assert row["f_pred_n"] is not None
        assert row["f_std_n"] is not None
        by_run.setdefault(row["run_id"], []).append(row["f_pred_n"])
    assert set(by_run) == {r["run_id"] for r in runs}
    for r in runs:
        truth = json.loads(Path(r["source_path"] + ".truth.json").read_text())
        need = truth["push_force_coulomb_n"]  # the simulator's friction law: 2.8 N (rock5) to 187 N (rock0)
        pred = by_run[r["run_id"]]
        assert all(-5.0 < f < 400.0 for f in pred), (truth["rock"], min(pred), max(pred))
        assert need / 2 < statistics.median(pred) < 2 * need, (truth["rock"], need, statistics.median(pred))
