"""Table schemas of the store, each with a version; the JSON schema files are generated from here.

A table's ``version`` changes whenever its columns change; :data:`STORE_SCHEMA_VERSION` changes when
the layout or any table changes in a way an older reader cannot read. ``scope`` says where a table
lives: ``"run"`` tables are written once per input (``runs/<run_id>/``), ``"features"`` tables once
per run and feature config (``features/<config_hash>/<run_id>/``), ``"store"`` tables one file per
row under a folder of their name (``models/<model_id>.parquet``: the model registry;
``evaluations/<model_id>.parquet``: models scored on the store's runs).

Regenerate the committed files with ``python -m workbench.store [OUT_DIR]`` (default
``schemas/store``, relative to the current directory).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final, Literal

import pyarrow as pa

from workbench.store import layout

__all__ = [
    "STORE_SCHEMA_VERSION",
    "TABLES",
    "Column",
    "Scope",
    "TableSchema",
    "main",
    "schema_document",
    "tables_in_scope",
    "type_name",
    "write_schema_files",
]

STORE_SCHEMA_VERSION: Final = 1

Scope = Literal["run", "features", "store"]


@dataclass(frozen=True, slots=True)
class Column:
    """One column: Arrow type, whether nulls are allowed, meaning and unit (None when unitless)."""

    name: str
    type: pa.DataType
    description: str
    unit: str | None = None
    nullable: bool = False
    since: int = 1
    """The table version that added the column: a unit stored in an older version of the table reads
    it as nulls (such a column is nullable)."""


@dataclass(frozen=True)
class TableSchema:
    """A versioned table: its columns (with meaning and units) and the Arrow schema built from them.

    ``compression`` is the Parquet codec (snappy where write speed matters most, zstd elsewhere);
    ``dictionary`` lists the string columns stored dictionary-encoded.
    """

    name: str
    version: int
    description: str
    scope: Scope
    columns: tuple[Column, ...]
    compression: Literal["snappy", "zstd"] = "zstd"
    schema: pa.Schema = field(init=False, repr=False, compare=False)
    dictionary: tuple[str, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        names = [c.name for c in self.columns]
        if len(set(names)) != len(names):
            raise ValueError(f"table {self.name!r} declares a column twice")
        for c in self.columns:
            if c.since > self.version or (c.since > 1 and not c.nullable):
                raise ValueError(f"column {c.name!r} of table {self.name!r}: a column added in a later "
                                 "version must be nullable and no later than the table's version")
        schema = pa.schema([pa.field(c.name, c.type, nullable=c.nullable) for c in self.columns])
        object.__setattr__(self, "schema", schema)
        strings = tuple(c.name for c in self.columns if pa.types.is_string(c.type))
        object.__setattr__(self, "dictionary", strings)

    @property
    def column_names(self) -> list[str]:
        return [c.name for c in self.columns]

    def column(self, name: str) -> Column:
        for c in self.columns:
            if c.name == name:
                return c
        raise KeyError(name)

    def empty(self) -> pa.Table:
        """A table with no rows and exactly this schema."""
        return self.schema.empty_table()

    @property
    def added_columns(self) -> tuple[Column, ...]:
        """The columns added after the table's first version (read as nulls from older units)."""
        return tuple(c for c in self.columns if c.since > 1)

    def readable_from(self, version: object) -> bool:
        """Whether a unit that stores this table in ``version`` can be read: this version, or an older
        one when every version since came with added columns only (read as nulls; a version that
        changed anything else declares no column ``since`` it, and older units are refused)."""
        if version == self.version:
            return True
        if not isinstance(version, int) or isinstance(version, bool) or not 1 <= version < self.version:
            return False
        added = {c.since for c in self.columns}
        return all(v in added for v in range(version + 1, self.version + 1))

    def upgrade(self, data: pa.Table, version: int) -> pa.Table:
        """Rows stored in table ``version`` with the columns added since then, as nulls."""
        for c in self.columns:
            if c.since > version and c.name not in data.column_names:
                data = data.append_column(pa.field(c.name, c.type, nullable=True),
                                          pa.nulls(data.num_rows, c.type))
        return data


_STR = pa.string()
_I32 = pa.int32()
_I64 = pa.int64()
_F32 = pa.float32()
_F64 = pa.float64()
_BOOL = pa.bool_()

_TIME_SOURCE = ("where stamp_ns comes from: 'header' (message header stamp) or 'log' (bag log time, "
                "used when the header stamp is zero or missing)")


def _run_id() -> Column:
    return Column("run_id", _STR, "content hash of the input the row comes from")


def _stamp(what: str = "the sample") -> Column:
    return Column("stamp_ns", _I64, f"time of {what} (header stamp, else log time), since the Unix epoch",
                  "ns")


def _log_time() -> Column:
    return Column("log_time_ns", _I64, "time the message was logged into the bag, since the Unix epoch", "ns")


def _topic(what: str = "the message") -> Column:
    return Column("topic", _STR, f"topic of {what}")


def _floats(names: str, kind: pa.DataType, description: str, unit: str | None,
            nullable: bool = False) -> tuple[Column, ...]:
    return tuple(Column(n, kind, description.format(n=n, axis=n[-1]), unit, nullable) for n in names.split())


_RUNS = TableSchema(
    "runs", 1, "one row per ingested input: where it came from, its extent, what was read and its health",
    "run",
    (
        _run_id(),
        Column("source_path", _STR, "absolute path of the input as given at ingest"),
        Column("format", _STR, "input format: 'ros1', 'ros2-sqlite3', 'ros2-mcap' or 'mcap'"),
        Column("storage", _STR, "storage container ('bag', 'sqlite3', 'mcap'), null when not known",
               nullable=True),
        Column("compression", _STR, "chunk or file compression ('none', 'lz4', 'zstd', 'bz2'), null when "
                                    "not known", nullable=True),
        Column("size_bytes", _I64, "size of the input on disk (all files of a rosbag2 directory)", "bytes"),
        Column("start_ns", _I64, "log time of the first message, since the Unix epoch; null when empty",
               "ns", nullable=True),
        Column("end_ns", _I64, "log time of the last message, since the Unix epoch; null when empty", "ns",
               nullable=True),
        Column("duration_s", _F64, "end_ns - start_ns in seconds (null when empty)", "s", nullable=True),
        Column("n_messages_announced", _I64, "message count the bag's index or metadata promises; null when "
                                             "it does not say", nullable=True),
        Column("n_messages_read", _I64, "messages actually read"),
        Column("n_frames", _I64, "point-cloud frames stored in the frames table"),
        Column("n_wrench", _I64, "wrench samples stored in the wrench table"),
        Column("health", _STR, "'ok', 'warnings' (read fully, see warnings) or 'damaged' (read in part)"),
        Column("warnings", pa.list_(_STR), "one-line data-quality notes collected while reading"),
        Column("ingested_at_ns", _I64, "wall-clock time of the ingest, since the Unix epoch", "ns"),
        Column("workbench_version", _STR, "workbench package version that wrote the run"),
        Column("config_json", _STR, "effective ingest config as JSON"),
        Column("features_config_hash", _STR, "hash of the feature config computed at ingest; null when no "
                                             "features were computed", nullable=True),
    ),
)

_TOPICS = TableSchema(
    "topics", 1, "one row per topic of an input: type, counts, time source and whether it was used", "run",
    (
        _run_id(),
        _topic("the stream"),
        Column("msgtype", _STR, "message type, normalised to pkg/msg/Type"),
        Column("n_messages", _I64, "messages read on this topic"),
        Column("n_announced", _I64, "messages the bag announces for this topic; null when it does not say",
               nullable=True),
        Column("time_source", _STR, "'header', 'log' or 'mixed' for the stored stamps; null when no message "
                                    "was decoded", nullable=True),
        Column("selected", _BOOL, "whether the ingest config selected this topic"),
        Column("decodable", _BOOL, "whether the workbench has a decoder for msgtype"),
        Column("note", _STR, "why a topic was skipped or what went wrong; null when nothing to say",
               nullable=True),
    ),
)

_FRAMES = TableSchema(
    "frames", 1, "one row per point-cloud message: time, size and bounding box of the valid points", "run",
    (
        _run_id(),
        Column("frame_index", _I32, "0-based index of the frame within its topic, in time order"),
        _stamp("the frame"),
        _log_time(),
        Column("time_source", _STR, _TIME_SOURCE),
        _topic("the cloud"),
        Column("frame_id", _STR, "coordinate frame of the points (header.frame_id)"),
        Column("width", _I32, "PointCloud2 width (points per row)"),
        Column("height", _I32, "PointCloud2 height (rows; 1 for unorganised clouds)"),
        Column("n_points", _I64, "points in the message (width * height)"),
        Column("n_valid", _I64, "points with finite x, y, z"),
        *_floats("x_min x_max y_min y_max z_min z_max", _F32,
                 "{n} of the valid points' {axis} coordinate in frame_id; null when no point is valid", "m",
                 nullable=True),
    ),
    compression="snappy",
)

_WRENCH = TableSchema(
    "wrench", 1, "one row per force-torque sample", "run",
    (
        _run_id(),
        _stamp(),
        _log_time(),
        _topic("the sample"),
        Column("frame_id", _STR, "coordinate frame of the sensor (header.frame_id; '' when absent)"),
        *_floats("fx fy fz", _F64, "force along {axis} in frame_id", "N"),
        *_floats("tx ty tz", _F64, "torque about {axis} in frame_id", "N m"),
    ),
    compression="snappy",
)

_CLOUDS = TableSchema(
    "clouds", 1, "downsampled copy of each point-cloud frame for viewing, one row per kept point", "run",
    (
        _run_id(),
        _topic("the cloud"),
        Column("frame_index", _I32, "frame_index of the frame in the frames table"),
        _stamp("the frame"),
        *_floats("x y z", _F32, "{axis} coordinate of the point in the cloud's frame_id", "m"),
    ),
    compression="snappy",
)

_TF = TableSchema(
    "tf", 2, "one row per transform from /tf and /tf_static", "run",
    (
        _run_id(),
        _stamp("the transform"),
        Column("parent_frame", _STR, "frame the transform maps into (header.frame_id)"),
        Column("child_frame", _STR, "frame the transform maps from (child_frame_id)"),
        Column("static", _BOOL, "true for /tf_static"),
        *_floats("tx ty tz", _F64, "translation along {axis} of child in parent", "m"),
        *_floats("qx qy qz qw", _F64, "rotation quaternion component {axis} (unit quaternion)", None),
        Column("frames_before", _I32, "frames read before this transform (the transform was known when "
               "frame frames_before and later ones were perceived; null in runs stored before version 2)",
               nullable=True, since=2),
    ),
)

_POSES = TableSchema(
    "poses", 1, "one row per pose sample (PoseStamped, Odometry and the like)", "run",
    (
        _run_id(),
        _topic("the pose"),
        _stamp("the pose"),
        Column("frame_id", _STR, "frame the pose is expressed in (header.frame_id)"),
        *_floats("px py pz", _F64, "position {axis} in frame_id", "m"),
        *_floats("qx qy qz qw", _F64, "orientation quaternion component {axis} (unit quaternion)", None),
    ),
)

_OBSTACLES = TableSchema(
    "obstacles", 1, "one row per obstacle (point cluster) found in a frame by the perception features",
    "features",
    (
        _run_id(),
        _stamp("the frame"),
        Column("frame_index", _I32, "frame_index of the frame in the frames table"),
        _topic("the cloud"),
        Column("obstacle", _I32, "0-based index of the obstacle within its frame"),
        Column("is_target", _BOOL, "whether this obstacle is the rock being pushed in this frame"),
        *_floats("cx cy cz", _F64, "mean of the obstacle's points, {axis} in the robot frame (x forward, "
                 "z up)", "m"),
        *_floats("dx dy dz", _F64, "axis-aligned bounding-box size along {axis} in the robot frame", "m"),
        Column("volume_m3", _F64, "bounding-box volume dx * dy * dz", "m^3"),
        Column("shape_rms", _F64, "the study's raw algebraic ellipsoid residual (RMS, depends on scale and "
                                  "position; NaN when the fit is degenerate)"),
        Column("shape_score", _F64, "scale- and position-invariant ellipsoid residual (low for ellipsoids, "
                                    "higher for boxes and angular rocks); the model's shape feature"),
        Column("n_points", _I32, "points in the obstacle's cluster"),
        Column("n_surface", _I32, "ground points around the obstacle used for the surface features"),
        *_floats("nx ny nz", _F64, "unit normal of the surface under the obstacle (plane fit, pointing up), "
                 "component {axis}", None),
        Column("theta_rad", _F64, "angle between the horizontal robot-to-obstacle displacement and the "
                                  "surface normal: pi/2 on flat ground, larger uphill, smaller downhill",
               "rad"),
        Column("slope_rad", _F64, "inclination of the surrounding ground from horizontal", "rad"),
        Column("g", _F64, "VPP score: g = delta / (V * E) * (1 - theta / pi), mapped to (0, 1) by "
                          "g / (1 + g)"),
        Column("vpp_class", _STR, "VPP class of the obstacle: 'S', 'P' or 'O'"),
        Column("config_hash", _STR, "hash of the feature config the row was computed with"),
    ),
)

_TARGET_POINTS = TableSchema(
    "target_points", 1, "what perception found in the last frame of a run that had a target obstacle: "
    "the target's points and the ground's, one row per point, in the robot frame at the frame's time "
    "(a cloud twin is built from them without reading the bag again)", "features",
    (
        _run_id(),
        _stamp("the frame"),
        Column("frame_index", _I32, "frame_index of the frame in the frames table"),
        _topic("the cloud"),
        Column("obstacle", _I32, "index of the target obstacle within its frame (obstacles table)"),
        *_floats("x y z", _F32, "{axis} coordinate of the point in the robot frame (x forward, z up)", "m"),
        Column("label", _I32, "what perception made of the point: the target's obstacle index, or -1 for "
                              "ground"),
        Column("config_hash", _STR, "hash of the feature config the points were labelled with"),
    ),
    compression="snappy",
)

_PUSH_EVENTS = TableSchema(
    "push_events", 1, "one row per push found in a run's force stream by the push-event detector",
    "features",
    (
        _run_id(),
        _topic("the wrench stream"),
        Column("event", _I32, "0-based index of the push within its run and topic, in time order"),
        Column("onset_ns", _I64, "contact onset: where the tared force left the noise band before the "
                                 "trigger (the wrench stamp clock)", "ns"),
        Column("trigger_ns", _I64, "first sample above the contact threshold", "ns"),
        Column("peak_ns", _I64, "time of the peak force", "ns"),
        Column("end_ns", _I64, "where the force fell back into the noise band (or the last sample)", "ns"),
        Column("f_max_n", _F64, "peak tared force magnitude over the push, after the optional low-pass "
                                "filter (the run's label)", "N"),
        Column("f_max_raw_n", _F64, "peak tared force magnitude of the unfiltered samples", "N"),
        Column("plateau_n", _F64, "median force over the sliding part (peak to release)", "N"),
        Column("plateau_s", _F64, "length of the sliding part", "s"),
        Column("duration_s", _F64, "end_ns - onset_ns", "s"),
        Column("outcome_guess", _STR, "outcome read from the signal's shape: 'moved', 'not_moved' or "
                                      "'unknown' (a person's label overrides it)"),
        Column("baseline_n", _F64, "magnitude of the tare (sensor bias plus tool weight) removed", "N"),
        Column("noise_n", _F64, "RMS of the tared filtered force magnitude over the tare window", "N"),
        Column("threshold_n", _F64, "contact threshold used: max(min_force_n, k_sigma * noise_n)", "N"),
        Column("n_samples", _I64, "force samples from onset to end"),
        Column("ended_in_contact", _BOOL, "the recording stopped while the force was above the threshold"),
        Column("saturated", _BOOL, "the sensor saturated during the push (f_max_n is a lower bound)"),
        Column("config_hash", _STR, "hash of the push-detector config the row was computed with"),
    ),
)

_PREDICTIONS = TableSchema(
    "predictions", 1, "one row per frame and target obstacle scored by a pushability model", "features",
    (
        _run_id(),
        _stamp("the frame"),
        Column("frame_index", _I32, "frame_index of the frame in the frames table"),
        _topic("the cloud"),
        Column("obstacle", _I32, "index of the target obstacle within its frame (obstacles table)"),
        Column("f_pred_n", _F64, "predicted peak push force (mean of the predictive distribution)", "N"),
        Column("f_std_n", _F64, "standard deviation of the predictive distribution", "N"),
        Column("p_pushable", _F64, "P(f_max <= delta_n) under the predictive normal distribution"),
        Column("delta_n", _F64, "force limit delta the decision uses", "N"),
        Column("vpp_class", _STR, "VPP class of the obstacle: 'S', 'P' or 'O'"),
        Column("decision", _STR, "'pushable', 'not_pushable', 'override' or 'unknown'"),
        Column("decision_source", _STR, "'model' (class P), 'vpp_static' (class S: not pushable without "
                                        "interaction), 'vpp_override' (class O) or 'missing_features' "
                                        "(class P with a NaN feature: decision unknown)"),
        Column("model_id", _STR, "id of the model that made the prediction (models table: a hash of its "
                                 "training data and configs)"),
    ),
)

_REPLAYS = TableSchema(
    "replays", 2, "one row per replay of a run's logged push against a MuJoCo twin (workbench replay); "
    "version 2 adds the ensemble replay's columns (null for a single twin)",
    "features",
    (
        _run_id(),
        Column("params_hash", _STR, "hash of the replay parameter file the twin was built with"),
        Column("twin_source", _STR, "what the twin was built from: 'truth' (a simulated run's ground truth "
                                    "sidecar) or 'cloud' (the run's perceived point cloud)"),
        Column("status", _STR, "'ok', 'no_wrench', 'no_target', 'unsettled' (the twin's rock did not come to "
                               "rest) or 'failed'"),
        Column("message", _STR, "why the run was not compared ('' when ok)"),
        Column("rmse_n", _F64, "RMSE of the tared push-axis force, twin vs log (NaN unless ok)", "N"),
        Column("rmse_50ms_n", _F64, "RMSE after a 50 ms moving average of both signals", "N"),
        Column("nrmse", _F64, "rmse_n over the logged peak force (unitless)"),
        Column("nrmse_50ms", _F64, "rmse_50ms_n over the logged peak force (unitless)"),
        Column("peak_error_n", _F64, "twin peak minus logged peak (50 ms average)", "N"),
        Column("plateau_error_n", _F64, "twin plateau minus logged plateau (sliding part, 50 ms average)",
               "N"),
        Column("lag_s", _F64, "shift applied to the twin's trace to match the log (log minus twin clock)",
               "s"),
        Column("moved_log", _BOOL, "whether the rock moved in the log (label or ground truth); null when "
                                   "unknown", nullable=True),
        Column("moved_sim", _BOOL, "whether the twin's rock moved; null when the push was not simulated",
               nullable=True),
        Column("mass_kg", _F64, "the twin rock's mass (NaN when no twin was built)", "kg"),
        Column("mu", _F64, "the twin's static rock-ground friction coefficient"),
        Column("slope_rad", _F64, "inclination of the twin's ground under the rock", "rad"),
        Column("seconds", _F64, "wall time of the replay", "s"),
        Column("ensemble_k", _I64, "twins of an ensemble replay (--ensemble) that were compared; null for a "
                                   "single twin, whose metrics above are then the median member's (the twin "
                                   "whose nrmse_50ms is the median)", nullable=True),
        Column("ensemble_seed", _I64, "seed the ensemble's twins were drawn with", nullable=True),
        Column("band_coverage", _F64, "fraction of the logged 50 ms-averaged push force's samples inside the "
                                      "ensemble's 5-95 % band (sensor noise included)", nullable=True),
        Column("band_width_n", _F64, "mean width of that band", "N", nullable=True),
        Column("p_moved", _F64, "fraction of the ensemble's twins whose rock moved", nullable=True),
        Column("peak_crps_n", _F64, "CRPS of the logged peak force against the twins' peaks "
                                    "(E|X - y| - 0.5 E|X - X'|)", "N", nullable=True),
        Column("plateau_crps_n", _F64, "CRPS of the logged plateau force against the twins' plateaus", "N",
               nullable=True),
    ),
)

_REPLAY_TRACES = TableSchema(
    "replay_traces", 2, "the logged and the twin's tared force at each compared F/T sample of a replay; "
    "version 2 adds an ensemble replay's band (null for a single twin)",
    "features",
    (
        _run_id(),
        Column("params_hash", _STR, "hash of the replay parameter file (see replays)"),
        _stamp("the logged F/T sample"),
        Column("f_log_n", _F64, "logged push-axis force, tared", "N"),
        Column("f_sim_n", _F64, "the twin's push-axis force at the same time (after the lag shift), tared",
               "N"),
        Column("fn_log_n", _F64, "logged normal force component, tared", "N"),
        Column("fn_sim_n", _F64, "the twin's normal force component, tared", "N"),
        Column("f_q05_n", _F64, "an ensemble replay's band: lower edge (the twins' 50 ms-averaged push "
                                "force, 5 % quantile, widened by the logged sensor noise; f_sim_n is the "
                                "median member's); null for a single twin or outside the samples all twins "
                                "share",
               "N", nullable=True),
        Column("f_q50_n", _F64, "the band's centre: the twins' pointwise median (50 ms average)", "N",
               nullable=True),
        Column("f_q95_n", _F64, "the band's upper edge (95 % quantile, widened by the sensor noise)", "N",
               nullable=True),
    ),
    compression="snappy",
)

_MODELS = TableSchema(
    "models", 1, "the model registry: one row per model 'workbench fit' made from the store, its file "
    "under models/ (the same data and configs give the same model_id and keep one row)", "store",
    (
        Column("model_id", _STR, "the model's id: a hash of the training table, the dataset and fit configs "
                                 "and the estimator (the same for a refit of the same data and configs)"),
        Column("created_ns", _I64, "when a model of this id was first fitted, since the Unix epoch", "ns"),
        Column("fitted_ns", _I64, "when it was last fitted (a refit of the same data and configs updates "
                                  "this and keeps created_ns); the latest model is the one fitted last",
               "ns"),
        Column("estimator", _STR, "the estimator's name ([model] estimator)"),
        Column("target", _STR, "the label column fitted: 'f_max_n' or 'f_max_raw_n'"),
        Column("features", pa.list_(_STR), "the model's input columns, in order"),
        Column("n_runs", _I64, "runs in the training table"),
        Column("n_rows", _I64, "frames (rows) in the training table"),
        Column("data_hash", _STR, "hash of the training table's rows and columns"),
        Column("config_hash", _STR, "hash of the effective dataset and fit configs"),
        Column("features_hash", _STR, "hash of the feature config of the training data (obstacles "
                                      "config_hash)"),
        Column("push_hash", _STR, "hash of the push-detector config that gave f_max (push_events "
                                  "config_hash)"),
        Column("split", _STR, "the headline split of the metrics: 'run' or 'random'"),
        Column("r2", _F64, "R2 on the headline split's test side (NaN when not available)"),
        Column("mae_n", _F64, "mean absolute error on the headline split's test side", "N"),
        Column("rmse_n", _F64, "root mean squared error on the headline split's test side", "N"),
        Column("config_json", _STR, "the effective dataset and fit configs as JSON"),
        Column("metrics_json", _STR, "the whole evaluation (both splits, CV, coefficients) as JSON"),
        Column("file", _STR, "the model file, relative to the store root (models/<model_id>.pkl)"),
        Column("workbench_version", _STR, "workbench package version that fitted the model"),
    ),
)

_EVALUATIONS = TableSchema(
    "evaluations", 1, "models scored on this store's labelled runs by 'workbench evaluate' (often a model "
    "fitted on another campaign): one row per model, the latest evaluation of it; metrics over every frame "
    "under the names 'workbench fit' gives them", "store",
    (
        Column("model_id", _STR, "the evaluated model's id (the models table of the store it was fitted on)"),
        Column("evaluated_ns", _I64, "when it was evaluated, since the Unix epoch", "ns"),
        Column("model_store", _STR, "the store the model was fitted on (absolute path; '' when its file is "
                                    "not in a store's models/ folder)"),
        Column("model_file", _STR, "the model file evaluated (absolute path)"),
        Column("estimator", _STR, "the model's estimator"),
        Column("features_hash", _STR, "the model's feature config: the obstacles config_hash scored"),
        Column("push_hash", _STR, "the model's push-detector config: the push_events config_hash of f_max"),
        Column("n_runs", _I64, "runs scored (valid label, target obstacle, push)"),
        Column("n_rows", _I64, "frames scored (rows with finite features)"),
        Column("n_shared_runs", _I64, "runs scored that the model was trained on (0 for another campaign)"),
        Column("r2", _F64, "censoring-aware R2 over every frame, as fit's r2 (NaN when not available)"),
        Column("mae_n", _F64, "censoring-aware mean absolute error over every frame, as fit's mae", "N"),
        Column("rmse_n", _F64, "censoring-aware root mean squared error over every frame", "N"),
        Column("r2_moved", _F64, "ordinary R2 over the frames whose rock moved"),
        Column("mae_moved_n", _F64, "mean absolute error over the frames whose rock moved", "N"),
        Column("rmse_moved_n", _F64, "root mean squared error over the frames whose rock moved", "N"),
        Column("n_moved", _I64, "frames whose rock moved"),
        Column("r2_all", _F64, "ordinary R2 over every frame, a held rock's bound taken as its target"),
        Column("r2_censored", _F64, "censoring-aware R2: a held rock predicted at or above its bound has no "
                                    "error"),
        Column("mae_censored_n", _F64, "censoring-aware mean absolute error", "N"),
        Column("rmse_censored_n", _F64, "censoring-aware root mean squared error", "N"),
        Column("n_censored", _I64, "frames whose rock held (f_max a lower bound)"),
        Column("coverage_68", _F64, "share of frames inside the central 68 % predictive interval"),
        Column("coverage_95", _F64, "share of frames inside the central 95 % predictive interval"),
        Column("accuracy", _F64, "accuracy of the pushable decision against the true outcome"),
        Column("f1", _F64, "F1 of the pushable decision (pushable the positive class)"),
        Column("run_r2_moved", _F64, "ordinary R2 over the runs whose rock moved, one value per run (the "
                                     "median prediction of its frames against its f_max)"),
        Column("run_mae_moved_n", _F64, "mean absolute error of the runs whose rock moved, per run", "N"),
        Column("metrics_json", _STR, "the whole evaluation as JSON: the metrics, why any is not available, "
                                     "the per-run rows and the model's in-campaign figures"),
        Column("workbench_version", _STR, "workbench package version that evaluated the model"),
    ),
)

TABLES: Final[Mapping[str, TableSchema]] = {
    t.name: t for t in (_RUNS, _TOPICS, _FRAMES, _WRENCH, _CLOUDS, _TF, _POSES, _OBSTACLES, _TARGET_POINTS,
                        _PUSH_EVENTS, _PREDICTIONS, _REPLAYS, _REPLAY_TRACES, _MODELS, _EVALUATIONS)
}
"""Every table of the store by name, in the order they are documented."""


def tables_in_scope(scope: Scope) -> list[TableSchema]:
    """The tables written to a unit of ``scope`` ("run" or "features")."""
    return [t for t in TABLES.values() if t.scope == scope]


def type_name(kind: pa.DataType) -> str:
    """Readable Arrow type name for the schema files: ``int64``, ``list<string>``, ..."""
    if pa.types.is_list(kind) or pa.types.is_large_list(kind):
        return f"list<{type_name(kind.value_type)}>"
    return str(kind)


def schema_document(table: TableSchema) -> dict[str, object]:
    """The JSON-ready description of one table (what ``<table>.v<version>.json`` holds)."""
    return {
        "name": table.name,
        "version": table.version,
        "description": table.description,
        "scope": table.scope,
        "compression": table.compression,
        "columns": [
            {"name": c.name, "type": type_name(c.type), "nullable": c.nullable, "unit": c.unit,
             "description": c.description}
            for c in table.columns
        ],
    }


def _store_document() -> dict[str, object]:
    return {
        "format": "workbench-store",
        "schema_version": STORE_SCHEMA_VERSION,
        "layout": {key: {"path": path, "description": text} for key, (path, text) in layout.LAYOUT.items()},
        "tables": {t.name: {"version": t.version, "scope": t.scope, "file": f"{t.name}.v{t.version}.json"}
                   for t in TABLES.values()},
    }


def _dump(doc: Mapping[str, object]) -> str:
    return json.dumps(doc, indent=2, ensure_ascii=False) + "\n"


def write_schema_files(out_dir: Path) -> list[Path]:
    """Write ``<table>.v<version>.json`` for every table and ``store.v<N>.json``; return their paths.

    Files of older versions already in ``out_dir`` are left alone (they document older stores).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    docs: list[tuple[str, Mapping[str, object]]] = [
        (f"{t.name}.v{t.version}.json", schema_document(t)) for t in TABLES.values()
    ]
    docs.append((f"store.v{STORE_SCHEMA_VERSION}.json", _store_document()))
    for filename, doc in docs:
        path = out_dir / filename
        path.write_text(_dump(doc), encoding="utf-8")
        written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    """``python -m workbench.store [OUT_DIR]``: regenerate the schema files."""
    args = sys.argv[1:] if argv is None else argv
    out = Path(args[0]) if args else Path("schemas") / "store"
    for path in write_schema_files(out):
        sys.stdout.write(f"{path}\n")
    return 0
