"""Issue #15 item 5: models belong to the store; the latest is the default of predict and report.

Before, ``fit`` wrote ``pushability-model.pkl`` in the working folder, ``report`` ignored it (``no
model: pass --model FILE``), and three fits of the same data gave three ids (the id hashed the file,
fit time included). Now ``fit`` registers the model in the store (``models/<id>.pkl`` and a row of the
``models`` table), its id is a hash of the training data, the configs and the estimator, a refit of
the same data and configs keeps the id and the one row (``created_ns`` stays, ``fitted_ns`` moves),
and ``predict`` and ``report`` use the model fitted last unless ``--model`` names a file or an id.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pyarrow as pa
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "analysis"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "report"))

from knownstore import make_known_store
from pushdata import linear_campaign, store_campaign

from workbench.analysis import FitConfig, load_model, model_id_for, table_hash
from workbench.app.model import ModelSetup, fit_model, predict, resolve_model
from workbench.cli.main import main
from workbench.core import AnalysisError
from workbench.report.sections import NO_MODEL
from workbench.store import ModelNameError, Store, verify_store


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    res = subprocess.run([sys.executable, "-m", "workbench", *args], capture_output=True, text=True,
                         check=False, timeout=300, cwd=cwd)
    assert res.returncode == 0, f"workbench {' '.join(args)}:\n{res.stdout}\n{res.stderr}"
    assert "Traceback" not in res.stderr
    return res


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, list[str]]:
    """A synthetic 12-run store and a config without cross-validation (a quick fit)."""
    base = tmp_path_factory.mktemp("registry")
    _store, ids = store_campaign(base / "store", linear_campaign(12, 3, seed=8, noise_n=0.5))
    config = base / "wb.toml"
    config.write_text("[model]\ncv_folds = 0\n", encoding="utf-8")
    return base / "store", config, ids


def test_two_fits_of_the_same_store_give_the_same_model_id_and_one_registry_row(campaign, tmp_path,
                                                                              capsys) -> None:
    root, config, _ids = campaign
    here = tmp_path / "work"
    here.mkdir()
    fit = ("fit", "--store", str(root), "--config", str(config), "--json")
    first = json.loads(run(*fit, cwd=here).stdout)
    second = json.loads(run(*fit, cwd=here).stdout)
    assert first["model_id"] == second["model_id"]
    assert first["registered"]["refitted"] is False
    assert second["registered"]["refitted"] is True
    assert second["registered"]["created_ns"] == first["registered"]["fitted_ns"]  # the first fit's time
    assert second["registered"]["fitted_ns"] > first["registered"]["fitted_ns"]
    assert Path(second["model"]) == root.resolve() / "models" / f"{first['model_id']}.pkl"
    assert list(here.iterdir()) == []  # no model file left in the working folder

    with pytest.raises(SystemExit):
        main(["models", "--store", str(root)])
    text = capsys.readouterr().out
    assert first["model_id"] in text
    assert "(1 row)" in text
    with pytest.raises(SystemExit):
        main(["models", "--store", str(root), "--json"])
    listed = json.loads(capsys.readouterr().out)
    assert [m["model_id"] for m in listed] == [first["model_id"]]
    [row] = listed
    assert (row["n_runs"], row["n_rows"], row["estimator"]) == (12, 36, "censored_bayes")
    assert row["created_ns"] == first["registered"]["fitted_ns"]
    assert load_model(Path(second["model"])).model_id == first["model_id"]


def test_another_config_is_another_model_and_the_latest_fit_is_the_default(campaign, tmp_path: Path) -> None:
    root, _config, ids = campaign
    a = fit_model(root, ModelSetup(model=FitConfig(cv_folds=0)))
    b = fit_model(root, ModelSetup(model=FitConfig(cv_folds=0, features=("volume_m3", "theta_rad"))),
                  tmp_path / "b.pkl")
    assert a.model.model_id != b.model.model_id
    assert load_model(tmp_path / "b.pkl").model_id == b.model.model_id  # --out writes a copy
    assert resolve_model(root)[0].model_id == b.model.model_id
    assert predict(root, run_ids=ids[:1], store_predictions=False).model.model_id == b.model.model_id
    again = fit_model(root, ModelSetup(model=FitConfig(cv_folds=0)))  # refitting makes it the latest again
    assert again.model.model_id == a.model.model_id
    assert resolve_model(root)[0].model_id == a.model.model_id
    assert resolve_model(root, b.model.model_id[:6])[0].model_id == b.model.model_id  # an id prefix
    assert resolve_model(root, tmp_path / "b.pkl")[0].model_id == b.model.model_id  # a file
    store = Store.open(root)
    assert store.query("SELECT count(*) AS n FROM models").to_pylist() == [{"n": 2}]
    with pytest.raises(ModelNameError, match="no model file or registered model 'ffffff'") as err:
        resolve_model(root, "ffffff")
    assert err.value.exit_code == 2
    with pytest.raises(AnalysisError, match="no model file"):
        resolve_model(root, tmp_path / "missing.pkl")


def test_the_data_hash_sees_values_not_chunks_and_the_id_sees_data_configs_and_estimator() -> None:
    table = pa.table({"run_id": ["a", "a", "b"], "f_max_n": [1.0, float("nan"), None], "n": [1, 2, 3]})
    rechunked = pa.concat_tables([table.slice(0, 1), table.slice(1)])
    assert table_hash(rechunked) == table_hash(table)
    changed = table.set_column(1, "f_max_n", pa.array([1.0, float("nan"), 2.0]))
    assert table_hash(changed) != table_hash(table)
    assert table_hash(table.rename_columns(["run_id", "f_n", "n"])) != table_hash(table)
    ids = {model_id_for("d", "c", "censored_bayes"), model_id_for("d2", "c", "censored_bayes"),
           model_id_for("d", "c2", "censored_bayes"), model_id_for("d", "c", "bayesian_ridge")}
    assert len(ids) == 4
    assert model_id_for("d", "c", "censored_bayes") == model_id_for("d", "c", "censored_bayes")


def test_a_store_without_models_says_how_to_get_one(tmp_path: Path) -> None:
    store_campaign(tmp_path / "store", linear_campaign(3, 2, seed=1))
    with pytest.raises(AnalysisError, match=r"no model in the store .*'workbench fit'"):
        resolve_model(tmp_path / "store")


def test_check_finds_a_registered_model_whose_file_is_gone(tmp_path: Path) -> None:
    root = tmp_path / "store"
    store_campaign(root, linear_campaign(6, 2, seed=2))
    fit = fit_model(root, ModelSetup(model=FitConfig(cv_folds=0, features=("volume_m3",))))
    assert verify_store(root).ok
    fit.path.unlink()
    [problem] = verify_store(root).problems
    assert (problem.kind, problem.path) == ("missing", fit.path)


def test_report_after_fit_has_a_model_section_without_flags(tmp_path: Path) -> None:
    root = make_known_store(tmp_path / "known")
    model_id = fit_model(root, ModelSetup(model=FitConfig(cv_folds=0))).model.model_id
    res = run("report", "--store", str(root), "--format", "html", "--out", str(tmp_path / "report"),
              "--max-traces", "2")
    html = (tmp_path / "report" / "report.html").read_text(encoding="utf-8")
    assert f"Model {model_id}" in html
    assert NO_MODEL not in html
    assert "no model" not in res.stdout
