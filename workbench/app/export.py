"""The viewer export use case (``workbench export-mcap``): a run's store tables as a Foxglove MCAP or a
Rerun recording.

For each run it reads the store only (unless ``full``): the frames and their viewing copy of the
cloud (``clouds``, in the cloud's own frame, carried into the robot frame through the stored tf as
ingest did, or the feature config's fallback extrinsic), the obstacles of the run's feature config,
tf, the wrench samples, push events, labels and, when the store has a model, the latest model's
predictions of the run. With ``full`` the clouds are read again from the run's bag at full
resolution through the one frame source (:mod:`workbench.app.frames`). The result is a
:class:`~workbench.viewer.RunScene` that :mod:`workbench.viewer` writes; one file per run, named
after its bag (with the run id appended when an earlier run of the same export had that name),
written atomically, and the Foxglove layout beside the MCAP files.
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from workbench import __version__
from workbench.app.faults import RUN_FAULTS, SkippedRun, fault_reason, skipped_from
from workbench.app.frames import FramesConfig, FrameSource, read_frames, transform_buffer
from workbench.app.perception import PerceptionConfig
from workbench.core import StoreError, UsageError, ViewerError, config_from_mapping
from workbench.decode import Transform
from workbench.io import Health, open_bag
from workbench.store import LABEL_FIELDS, Store, atomic_path, bag_stem
from workbench.viewer import (
    CloudFrame,
    ForceSeries,
    ObstacleView,
    PushMark,
    RunScene,
    load_rerun,
    write_layout,
    write_mcap,
    write_rrd,
)

__all__ = [
    "EXPORT_FORMATS",
    "ExportFormat",
    "ExportResult",
    "ExportSetup",
    "ExportedRun",
    "export_runs",
    "load_scene",
]

ExportFormat = Literal["mcap", "rrd"]
EXPORT_FORMATS: Final[Mapping[str, Callable[[RunScene, Path], Path]]] = {"mcap": write_mcap, "rrd": write_rrd}
"""The writer of each ``--format``."""


@dataclass(frozen=True)
class ExportSetup:
    """What ``export-mcap`` exports: the runs (names as the store resolves them), the folder, the
    format and whether the clouds are read again from the bags at full resolution."""

    runs: tuple[str, ...]
    out: Path
    fmt: ExportFormat = "mcap"
    full: bool = False

    def __post_init__(self) -> None:
        if self.fmt not in EXPORT_FORMATS:
            raise UsageError(f"unknown export format {self.fmt!r}; choose one of {', '.join(EXPORT_FORMATS)}")
        if not self.runs:
            raise UsageError("name at least one run to export (see 'workbench runs')")


@dataclass(frozen=True)
class ExportedRun:
    """One file written: the run, its file, how many frames, cloud points and force samples it holds,
    and notes (a fallback extrinsic, a run without features)."""

    run_id: str
    name: str
    path: Path
    n_frames: int
    n_points: int
    n_force: int
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class ExportResult:
    """The files written, the layout beside them (MCAP only) and the runs that could not be exported."""

    exported: tuple[ExportedRun, ...]
    layout: Path | None
    skipped: tuple[SkippedRun, ...] = ()


def export_runs(store_root: Path, setup: ExportSetup,
                on_run: Callable[[ExportedRun], None] | None = None) -> ExportResult:
    """Export every run of ``setup`` from the store at ``store_root`` (see the module docstring).

    A store that is not there is a StoreError, a run name that matches no run (or several) a usage
    error (exit 2), an output folder that cannot be made or written a :class:`ViewerError`, all before
    anything is written; a run whose export fails (a bag gone for ``full``) is skipped with the reason
    and the others go on."""
    store = Store.open(store_root, readonly=True)
    run_ids = store.resolve_runs(setup.runs)
    if setup.fmt == "rrd":
        load_rerun()  # the extra is missing: one error before anything is written
    out = _output_dir(setup.out)
    write = EXPORT_FORMATS[setup.fmt]
    done: list[ExportedRun] = []
    skipped: dict[str, str] = {}
    robot_frames: list[str] = []
    used: set[str] = set()  # two bags of one name in other folders: the second gets its id appended
    for run_id in run_ids:
        try:
            scene, notes = load_scene(store, run_id, full=setup.full)
            stem = scene.name if scene.name not in used else f"{scene.name}-{run_id[:12]}"
            path = out / f"{stem}.{setup.fmt}"
            _refuse_source(store, run_id, path)
            with atomic_path(path) as tmp:  # a run that fails half-way leaves no file
                write(scene, tmp)
            used.add(stem)
        except RUN_FAULTS as err:
            skipped[run_id] = fault_reason(err)
            continue
        except OSError as err:
            where = err.filename or out
            raise ViewerError(f"cannot write {where} ({err.strerror or err}); check --out") from err
        robot_frames.append(scene.robot_frame)
        item = ExportedRun(run_id, scene.name, path, len(scene.frames),
                           sum(len(f.points_m) for f in scene.frames),
                           sum(len(s.stamp_ns) for s in scene.forces), notes)
        done.append(item)
        if on_run is not None:
            on_run(item)
    layout = write_layout(out, robot_frames[0]) if setup.fmt == "mcap" and done else None
    return ExportResult(tuple(done), layout, skipped_from("export", skipped))


def _output_dir(out: Path) -> Path:
    """``out``, made when missing; a ViewerError naming it when it cannot be made or written."""
    out = Path(out).expanduser()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ViewerError(f"cannot create the output folder {out} ({err.strerror or err}); pass --out with a "
                          "writable folder") from err
    if not out.is_dir():
        raise ViewerError(f"{out} is not a folder; pass --out with a folder")
    if not os.access(out, os.W_OK | os.X_OK):
        raise ViewerError(f"cannot write to {out} (permission denied); pass --out with a writable folder")
    return out


def _refuse_source(store: Store, run_id: str, path: Path) -> None:
    [row] = store.table("runs", [run_id]).select(["source_path"]).to_pylist()
    source = Path(str(row["source_path"]))
    if path.resolve() == source.resolve():
        raise ViewerError(f"{path} is the run's own bag; pass --out with another folder")


def load_scene(store: Store, run_id: str, *, full: bool = False) -> tuple[RunScene, tuple[str, ...]]:
    """The :class:`RunScene` of one run and notes about it (see the module docstring)."""
    [run] = store.table("runs", [run_id]).to_pylist()
    source = Path(str(run["source_path"]))
    notes: list[str] = []
    key = _feature_key(store, run_id, run.get("features_config_hash"))
    if key is None:
        notes.append("no perception features: the cloud is uncoloured and there are no boxes")
    frames_cfg = _frames_config(store, run_id, key)
    tf_rows = store.table("tf", [run_id]).to_pylist()
    frame_rows = store.table("frames", [run_id]).select(
        ["frame_index", "topic", "stamp_ns", "log_time_ns", "frame_id"]).to_pylist()
    model = _latest_model(store)
    model_id = None if model is None else model[0]
    obstacles = _obstacles(store, run_id, key, model_id)
    health = Health()
    if full:
        points = _full_points(source, frames_cfg, frame_rows, health)
    else:
        points = _view_points(store, run_id, frames_cfg, frame_rows, tf_rows, health)
    notes.extend(health.warnings)
    frames = tuple(
        CloudFrame(int(f["frame_index"]), int(f["stamp_ns"]), str(f["topic"]),
                   points.get((str(f["topic"]), int(f["frame_index"])), np.zeros((0, 3), np.float32)),
                   tuple(obstacles.get((str(f["topic"]), int(f["frame_index"])), ())), key is not None)
        for f in sorted(frame_rows, key=_frame_order))
    label = store.labels.label(run_id)
    labels = {str(f): _label_text(label.value(f)) for f in LABEL_FIELDS if label.value(f) is not None}
    start = run.get("start_ns")
    start_ns = int(start) if start is not None else min((f.stamp_ns for f in frames), default=0)
    metadata = {"run_id": run_id, "bag": str(source), "features_config_hash": key or "",
                "model_id": model_id or "", "clouds": "full resolution" if full else "viewing copy",
                "robot_frame": frames_cfg.robot_frame, "workbench_version": __version__}
    scene = RunScene(run_id, bag_stem(str(source)), frames_cfg.robot_frame, start_ns, frames,
                     _transforms(tf_rows), _forces(store, run_id),
                     _pushes(store, run_id, None if model is None else model[1]),
                     labels, metadata)
    return scene, tuple(notes)


def _frame_order(row: Mapping[str, Any]) -> tuple[int, str, int]:
    return int(row["stamp_ns"]), str(row["topic"]), int(row["frame_index"])


def _label_text(value: object) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, tuple):
        return f"{value[0]}..{value[1]} ns"
    return str(value)


def _feature_key(store: Store, run_id: str, own: object) -> str | None:
    """The feature config to show: the one the run was ingested with, else the first that has it."""
    if isinstance(own, str) and store.has_run(run_id, own):
        return own
    return next((k for k in store.feature_keys() if store.has_run(run_id, k)), None)


def _frames_config(store: Store, run_id: str, key: str | None) -> FramesConfig:
    """The ``[frames]`` of the feature config the run's features recorded (the defaults without one)."""
    if key is None:
        return FramesConfig()
    prov = store.manifest(run_id, key).get("provenance")
    doc = prov.get("feature_config") if isinstance(prov, dict) else None
    if not isinstance(doc, Mapping):
        return FramesConfig()
    try:
        return config_from_mapping(PerceptionConfig, doc, where="the recorded feature config").frames
    except (UsageError, TypeError, ValueError):
        return FramesConfig()


def _latest_model(store: Store) -> tuple[str, str] | None:
    """(model id, push config hash) of the model fitted last; None when the store has none."""
    try:
        entry = store.models.latest()
        rows = store.models.table().select(["model_id", "push_hash"]).to_pylist()
    except StoreError:
        return None
    if entry is None:
        return None
    push = next((str(r["push_hash"]) for r in rows if r["model_id"] == entry.model_id), "")
    return entry.model_id, push


def _obstacles(store: Store, run_id: str, key: str | None, model_id: str | None
               ) -> dict[tuple[str, int], list[ObstacleView]]:
    """The run's obstacles by (topic, frame index), with the latest model's prediction on the target."""
    if key is None:
        return {}
    preds: dict[tuple[str, int, int], Mapping[str, Any]] = {}
    if model_id is not None and store.has_run(run_id, model_id):
        for p in store.table("predictions", [run_id], scope_key=model_id).to_pylist():
            preds[(str(p["topic"]), int(p["frame_index"]), int(p["obstacle"]))] = p
    out: dict[tuple[str, int], list[ObstacleView]] = defaultdict(list)
    for r in store.table("obstacles", [run_id], scope_key=key).to_pylist():
        where = (str(r["topic"]), int(r["frame_index"]))
        p = preds.get((*where, int(r["obstacle"])))
        out[where].append(ObstacleView(
            int(r["obstacle"]), bool(r["is_target"]), (float(r["cx"]), float(r["cy"]), float(r["cz"])),
            (float(r["dx"]), float(r["dy"]), float(r["dz"])),
            (float(r["nx"]), float(r["ny"]), float(r["nz"])),
            float(r["volume_m3"]), float(r["theta_rad"]), float(r["g"]), str(r["vpp_class"]),
            None if p is None else float(p["f_pred_n"]), None if p is None else float(p["f_std_n"]),
            None if p is None else float(p["p_pushable"])))
    return out


def _view_points(store: Store, run_id: str, frames_cfg: FramesConfig, frame_rows: Sequence[Mapping[str, Any]],
                 tf_rows: Sequence[Mapping[str, Any]], health: Health
                 ) -> dict[tuple[str, int], npt.NDArray[np.float32]]:
    """The viewing copy of each frame's cloud, in the robot frame."""
    source = FrameSource(frames_cfg, health)
    source.tf = transform_buffer(tf_rows)
    frame_ids = {(str(f["topic"]), int(f["frame_index"])): str(f["frame_id"]) for f in frame_rows}
    clouds = store.table("clouds", [run_id])
    xyz = np.column_stack([clouds.column(c).to_numpy() for c in ("x", "y", "z")]).astype(np.float64)
    out: dict[tuple[str, int], npt.NDArray[np.float32]] = {}
    for (topic, index, stamp), rows in _groups(clouds).items():
        m = source.robot_matrix(frame_ids.get((topic, index), ""), stamp)
        out[(topic, index)] = (xyz[rows] @ m[:3, :3].T + m[:3, 3]).astype(np.float32)
    return out


def _groups(clouds: pa.Table) -> dict[tuple[str, int, int], npt.NDArray[np.int64]]:
    """Row indices of each (topic, frame index, stamp) of a ``clouds`` table."""
    topics = clouds.column("topic").to_pylist()
    index = clouds.column("frame_index").to_numpy()
    stamps = clouds.column("stamp_ns").to_numpy()
    rows: dict[tuple[str, int, int], list[int]] = defaultdict(list)
    for i, (t, f, s) in enumerate(zip(topics, index.tolist(), stamps.tolist(), strict=True)):
        rows[(str(t), int(f), int(s))].append(i)
    return {k: np.asarray(v, dtype=np.int64) for k, v in rows.items()}


def _full_points(source_path: Path, frames_cfg: FramesConfig, frame_rows: Sequence[Mapping[str, Any]],
                 health: Health) -> dict[tuple[str, int], npt.NDArray[np.float32]]:
    """Every frame's cloud read again from the bag at full resolution, in the robot frame (finite
    points only)."""
    if not source_path.exists():
        raise ViewerError(f"{source_path}: the run's bag is not there, so --full cannot read its clouds; "
                          "export the viewing copy without --full")
    out: dict[tuple[str, int], npt.NDArray[np.float32]] = {}
    with open_bag(source_path) as reader:
        source = FrameSource(frames_cfg, health)
        for frame, cloud in read_frames(reader, source, frame_rows):
            m = source.robot_matrix(cloud.frame_id, int(frame["stamp_ns"]))
            pts = np.asarray(cloud.xyz, dtype=np.float64).reshape(-1, 3)
            pts = pts[np.isfinite(pts).all(axis=1)]
            out[(str(frame["topic"]), int(frame["frame_index"]))] = (pts @ m[:3, :3].T + m[:3, 3]).astype(
                np.float32)
    return out


def _transforms(rows: Sequence[Mapping[str, Any]]) -> tuple[Transform, ...]:
    return tuple(Transform(int(r["stamp_ns"]), str(r["parent_frame"]), str(r["child_frame"]),
                                 (float(r["tx"]), float(r["ty"]), float(r["tz"])),
                                 (float(r["qx"]), float(r["qy"]), float(r["qz"]), float(r["qw"])),
                                 bool(r["static"]))
                 for r in sorted(rows, key=lambda r: int(r["stamp_ns"])))


def _forces(store: Store, run_id: str) -> tuple[ForceSeries, ...]:
    """Each wrench topic's force samples in time order, the topic with the most samples first."""
    w = store.table("wrench", [run_id])
    topics = w.column("topic").to_numpy(zero_copy_only=False).astype(str)
    stamps = w.column("stamp_ns").to_numpy().astype(np.int64)
    force = np.column_stack([w.column(c).to_numpy() for c in ("fx", "fy", "fz")]).astype(np.float64)
    frame_ids = w.column("frame_id").to_pylist()
    series = []
    for topic in sorted(set(topics.tolist()), key=lambda t: (-int((topics == t).sum()), t)):
        rows = np.flatnonzero(topics == topic)
        rows = rows[np.argsort(stamps[rows], kind="stable")]
        series.append(ForceSeries(topic, str(frame_ids[int(rows[0])]), stamps[rows], force[rows]))
    return tuple(series)


def _pushes(store: Store, run_id: str, wanted: str | None) -> tuple[PushMark, ...]:
    """The run's push events of one push config: ``wanted`` (the latest model's), else the first."""
    table = store.table("push_events", [run_id])
    if table.num_rows == 0:
        return ()
    rows = table.to_pylist()
    keys = sorted({str(r["config_hash"]) for r in rows})
    key = wanted if wanted in keys else keys[0]
    return tuple(PushMark(str(r["topic"]), int(r["event"]), int(r["onset_ns"]), int(r["peak_ns"]),
                          int(r["end_ns"]), float(r["f_max_n"]), str(r["outcome_guess"]))
                 for r in sorted(rows, key=lambda r: (int(r["onset_ns"]), str(r["topic"])))
                 if str(r["config_hash"]) == key)
