"""Table schemas: the contract other layers write against, and the generated schema files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pyarrow as pa
import pytest

from workbench.store import STORE_SCHEMA_VERSION, TABLES, write_schema_files

REPO = Path(__file__).resolve().parents[2]
COMMITTED = REPO / "schemas" / "store"

# The columns the app writes; more may be added, none of these renamed without a version bump.
CONTRACT = {
    "runs": "run_id source_path format storage compression size_bytes start_ns end_ns duration_s "
            "n_messages_announced n_messages_read n_frames n_wrench health warnings ingested_at_ns "
            "workbench_version config_json features_config_hash",
    "topics": "run_id topic msgtype n_messages n_announced time_source selected decodable note",
    "frames": "run_id frame_index stamp_ns log_time_ns time_source topic frame_id width height n_points "
              "n_valid x_min x_max y_min y_max z_min z_max",
    "wrench": "run_id stamp_ns log_time_ns topic frame_id fx fy fz tx ty tz",
    "clouds": "run_id topic frame_index stamp_ns x y z",
    "tf": "run_id stamp_ns parent_frame child_frame static tx ty tz qx qy qz qw",
    "poses": "run_id topic stamp_ns frame_id px py pz qx qy qz qw",
    "obstacles": "run_id stamp_ns frame_index topic obstacle is_target cx cy cz dx dy dz volume_m3 shape_rms "
                 "shape_score n_points n_surface nx ny nz theta_rad slope_rad g vpp_class config_hash",
    "target_points": "run_id stamp_ns frame_index topic obstacle x y z label config_hash",
    "push_events": "run_id topic event onset_ns trigger_ns peak_ns end_ns f_max_n f_max_raw_n plateau_n",
    "predictions": "run_id stamp_ns frame_index topic obstacle f_pred_n f_std_n p_pushable delta_n vpp_class "
                   "decision",
    "replays": "run_id params_hash twin_source status message rmse_n rmse_50ms_n nrmse nrmse_50ms "
               "peak_error_n plateau_error_n lag_s moved_log moved_sim mass_kg mu slope_rad seconds "
               "ensemble_k ensemble_seed band_coverage band_width_n p_moved peak_crps_n plateau_crps_n",
    "replay_traces": "run_id params_hash stamp_ns f_log_n f_sim_n fn_log_n fn_sim_n f_q05_n f_q50_n f_q95_n",
    "models": "model_id created_ns fitted_ns estimator target features n_runs n_rows data_hash config_hash "
              "features_hash push_hash",
    "evaluations": "model_id evaluated_ns model_store model_file estimator features_hash push_hash n_runs "
                   "n_rows n_shared_runs r2 mae_n rmse_n r2_moved mae_moved_n rmse_moved_n n_moved r2_all "
                   "r2_censored mae_censored_n rmse_censored_n n_censored coverage_68 coverage_95 accuracy "
                   "f1",
}
FEATURE_TABLES = {"obstacles", "target_points", "push_events", "predictions", "replays", "replay_traces"}
STORE_TABLES = {"models", "evaluations"}  # one row file per entry under <root>/<table>/, not per run


def test_the_committed_schema_files_are_generated_from_the_code(tmp_path):
    generated = write_schema_files(tmp_path)
    assert {p.name for p in generated} == {*(f"{t.name}.v{t.version}.json" for t in TABLES.values()),
                                           f"store.v{STORE_SCHEMA_VERSION}.json"}
    for path in generated:
        committed = COMMITTED / path.name
        assert committed.is_file(), f"{committed} is missing: run 'python -m workbench.store'"
        assert committed.read_text() == path.read_text(), (
            f"{committed} differs from the code: run 'python -m workbench.store' (and bump the table "
            "version if its columns changed)")


def test_the_regeneration_command_writes_the_same_files(tmp_path):
    out = subprocess.run([sys.executable, "-m", "workbench.store", str(tmp_path)], capture_output=True,
                         text=True, check=True)
    assert out.stderr == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in write_schema_files(tmp_path))


@pytest.mark.parametrize("name", list(CONTRACT))
def test_each_table_has_the_columns_the_app_writes(name):
    assert TABLES[name].column_names[: len(CONTRACT[name].split())] == CONTRACT[name].split()


def test_every_table_is_versioned_and_every_column_described():
    assert set(TABLES) == set(CONTRACT)
    for table in TABLES.values():
        assert table.version >= 1
        if table.name in STORE_TABLES:
            assert table.scope == "store"
            assert table.column_names[0].endswith("_id")
        else:
            assert table.column_names[0] == "run_id"
            assert table.scope == ("features" if table.name in FEATURE_TABLES else "run")
        for col in table.columns:
            assert col.description, f"{table.name}.{col.name} has no description"


def test_times_are_integer_nanoseconds_and_units_are_declared():
    for table in TABLES.values():
        for col in table.columns:
            if col.name.endswith("_ns"):
                assert col.type == pa.int64(), f"{table.name}.{col.name}"
                assert col.unit == "ns"
            if col.name.endswith("_m3"):
                assert col.unit == "m^3"
            if col.name.endswith("_rad"):
                assert col.unit == "rad"


def test_a_schema_file_lists_columns_with_type_nullability_unit_and_description():
    doc = json.loads((COMMITTED / "frames.v1.json").read_text())
    assert doc["name"] == "frames"
    x_min = next(c for c in doc["columns"] if c["name"] == "x_min")
    assert x_min == {"name": "x_min", "type": "float", "nullable": True, "unit": "m",
                     "description": x_min["description"]}
    warnings = next(c for c in json.loads((COMMITTED / "runs.v1.json").read_text())["columns"]
                    if c["name"] == "warnings")
    assert warnings["type"] == "list<string>"
