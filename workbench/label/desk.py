"""The labelling desk: a store's runs with their labels, validated label writes, run data for viewing.

Both the command line (through :mod:`workbench.app.label`) and the web page work through one
:class:`LabelDesk`, so a value the page accepts is a value the command line accepts and the other way
round. Reading run data for viewing is defensive: a run without wrench samples, perception features
or push events gives empty answers, not errors.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Final

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc

from workbench.core import LabelError, StoreError
from workbench.label.cloud import Box3, classify_points, quaternion_matrix, to_parent
from workbench.label.trace import ForceTrace, force_trace
from workbench.label.vocabulary import REQUIRED_FIELDS, LabelInputError, Vocabulary
from workbench.store import (
    BAG_SUFFIXES,
    TABLES,
    AmbiguousRunError,
    Label,
    LabelChange,
    LabelEvent,
    RunName,
    RunNotFoundError,
    Store,
    WriteResult,
    bag_name,
    bag_stem,
    resolve_run,
)

__all__ = ["BAG_SUFFIXES", "CloudFrame", "LabelDesk", "PushMark", "RunInfo", "UnknownRunError"]

_TARGET_FEATURES: Final = ("volume_m3", "shape_score", "shape_rms", "theta_rad", "slope_rad", "g",
                           "vpp_class", "dx", "dy", "dz", "n_points")


class UnknownRunError(LabelInputError):
    """No run of the store matches the id, prefix, bag name or path given."""


@dataclass(frozen=True, slots=True)
class RunInfo:
    """A committed run as the labelling page lists it (from the ``runs`` table)."""

    run_id: str
    source_path: str
    name: str
    stem: str
    format: str
    start_ns: int | None
    end_ns: int | None
    duration_s: float | None
    health: str
    warnings: tuple[str, ...] = ()
    n_frames: int = 0
    n_wrench: int = 0
    features_config_hash: str | None = None


@dataclass(frozen=True, slots=True)
class PushMark:
    """A detected push event of a run (from the ``push_events`` table when it has rows): times in ns."""

    event: int
    onset_ns: int | None
    peak_ns: int | None
    end_ns: int | None
    f_max_n: float | None
    outcome_guess: str | None = None


@dataclass(frozen=True, eq=False)
class CloudFrame:
    """One frame of a run's viewing cloud, ready to draw.

    ``xyz`` float32 (N, 3) in ``frame_id`` (the parent frame of a static transform from the cloud's
    frame when the run has one, else the cloud's own frame ``source_frame_id``); ``classes`` int8
    (N,) from :mod:`workbench.label.cloud`; ``frames`` the frame indices available; ``target`` the
    perception features of the target obstacle in this frame (None when there is none).
    """

    frame_index: int | None
    frames: tuple[int, ...]
    stamp_ns: int | None
    topic: str | None
    frame_id: str
    source_frame_id: str
    xyz: npt.NDArray[np.float32]
    classes: npt.NDArray[np.int8]
    n_points: int
    boxes: tuple[Box3, ...] = ()
    target: Mapping[str, object] | None = None
    obstacles: tuple[Mapping[str, object], ...] = field(default_factory=tuple)


def _run_info(row: Mapping[str, object]) -> RunInfo:
    source = str(row["source_path"])
    warnings = row.get("warnings") or []
    assert isinstance(warnings, list)

    def opt_int(key: str) -> int | None:
        v = row.get(key)
        return None if v is None else int(v)  # type: ignore[call-overload]

    duration = row.get("duration_s")
    return RunInfo(
        run_id=str(row["run_id"]), source_path=source, name=bag_name(source), stem=bag_stem(source),
        format=str(row["format"]), start_ns=opt_int("start_ns"), end_ns=opt_int("end_ns"),
        duration_s=None if duration is None else float(duration),  # type: ignore[arg-type]
        health=str(row["health"]), warnings=tuple(str(w) for w in warnings),
        n_frames=opt_int("n_frames") or 0, n_wrench=opt_int("n_wrench") or 0,
        features_config_hash=None if row.get("features_config_hash") is None
        else str(row["features_config_hash"]))


class LabelDesk:
    """The runs of ``store`` and their labels under ``vocabulary`` (see the module docstring).

    Safe to share between threads (the web server's): the run list is cached and refreshed when
    the store's set of runs changes; every label read and write goes to the label database.
    """

    def __init__(self, store: Store, vocabulary: Vocabulary | None = None) -> None:
        self.store = store
        self.vocabulary = vocabulary or Vocabulary()
        self._lock = threading.Lock()
        self._cached: tuple[tuple[str, ...], dict[str, RunInfo]] = ((), {})

    # -- runs ------------------------------------------------------------------------------------

    def _catalogue(self) -> dict[str, RunInfo]:
        ids = tuple(self.store.run_ids())
        with self._lock:
            if self._cached[0] == ids:
                return self._cached[1]
        rows = self.store.table("runs", list(ids)).to_pylist() if ids else []
        infos = {info.run_id: info for info in map(_run_info, rows)}
        with self._lock:
            self._cached = (ids, infos)
        return infos

    def runs(self) -> list[RunInfo]:
        """Every committed run, by file name then run id."""
        return sorted(self._catalogue().values(), key=lambda r: (r.stem, r.run_id))

    def run(self, run_id: str) -> RunInfo:
        """The run with exactly this id, else :class:`UnknownRunError`."""
        info = self._catalogue().get(run_id) if isinstance(run_id, str) else None
        if info is None:
            raise UnknownRunError(f"no run {str(run_id)[:80]!r} in the store at {self.store.root}")
        return info

    def resolve(self, token: str) -> RunInfo:
        """The run meant by ``token``: a run id, a unique prefix of one, the run's bag name (with or
        without its suffix) or a path to its bag, by the store's rules (:mod:`workbench.store.runs`).
        Raises :class:`UnknownRunError` or, when several runs match, :class:`LabelInputError` listing
        them."""
        runs = self._catalogue()
        names = [RunName(r.run_id, r.source_path) for r in runs.values()]
        try:
            return runs[resolve_run(token, names, where=f"the store at {self.store.root}")]
        except RunNotFoundError as err:
            raise UnknownRunError(str(err)) from err
        except AmbiguousRunError as err:
            raise LabelInputError(str(err)) from err

    # -- labels ----------------------------------------------------------------------------------

    def labels(self) -> dict[str, Label]:
        """Current labels of every run that has label events."""
        return self.store.labels.current()

    def label(self, run_id: str) -> Label:
        """Current label of one run (all unset, version 0, when it has none)."""
        return self.store.labels.label(run_id)

    @staticmethod
    def is_labelled(label: Label | None) -> bool:
        """True when every field of :data:`REQUIRED_FIELDS` is set."""
        return label is not None and all(label.value(f) is not None for f in REQUIRED_FIELDS)

    def history(self, run_id: str | None = None) -> list[LabelEvent]:
        """Label events of one run (or of all runs), oldest first."""
        return self.store.labels.history(run_id)

    def version(self) -> int:
        """Id of the latest label event of the store (0 when none): it changes with every write."""
        return self.store.labels.version()

    def change(self, run_id: str, name: str, value: object) -> LabelChange:
        """A checked change of a committed run; :class:`LabelInputError` for a bad field or value."""
        self.run(run_id)
        checked = self.vocabulary.check(name, value)
        return LabelChange(run_id, name, checked)  # type: ignore[arg-type]

    def write(self, changes: Sequence[LabelChange], *, author: str, source: str,
              expected: Mapping[str, int] | None = None, client_key: str | None = None) -> WriteResult:
        """Write ``changes`` (built with :meth:`change`) in one transaction; see LabelLog.write."""
        try:
            return self.store.labels.write(changes, author=author, source=source, expected=expected,
                                           client_key=client_key)
        except StoreError as err:
            raise LabelError(str(err)) from err

    def undo(self, run_id: str, *, author: str, expected: int | None = None) -> WriteResult:
        """Revert the latest change of a run not undone yet; LabelError when there is none left."""
        info = self.run(run_id)
        try:
            result = self.store.labels.undo(run_id, author=author, expected=expected)
        except StoreError as err:
            raise LabelError(str(err)) from err
        if not result.events:
            raise LabelError(f"run {run_id[:12]} ({info.name}) has no label change left to undo")
        return result

    # -- viewing ---------------------------------------------------------------------------------

    def export_command(self, run_id: str, out: str = "exports") -> str:
        """The shell command that writes the run as an MCAP for Foxglove (``workbench export-mcap``),
        naming it by its bag name when no other run has that name, else by its id."""
        import shlex

        info = self.run(run_id)
        same = [r for r in self._catalogue().values() if r.stem == info.stem]
        name = info.stem if len(same) == 1 and info.stem else info.run_id
        return (f"workbench export-mcap {shlex.quote(name)} --store {shlex.quote(str(self.store.root))} "
                f"--out {shlex.quote(out)}")

    def trace(self, run_id: str, *, max_points: int = 2000) -> ForceTrace:
        """Force magnitude of the run, seconds since the run's start (see :func:`force_trace`)."""
        info = self.run(run_id)
        wrench = self.store.table("wrench", [run_id]) if info.n_wrench else TABLES["wrench"].empty()
        origin = info.start_ns
        if origin is None:
            origin = int(pc.min(wrench.column("stamp_ns")).as_py() or 0) if wrench.num_rows else 0
        return force_trace(wrench, origin, max_points=max_points)

    def _config_rows(self, table: pa.Table, info: RunInfo) -> pa.Table:
        """Rows of one feature config: the run's own, else the first config that has rows."""
        if "config_hash" not in table.column_names or table.num_rows == 0:
            return table
        hashes = sorted(set(table.column("config_hash").to_pylist()))
        key = info.features_config_hash if info.features_config_hash in hashes else hashes[0]
        return table.filter(pc.equal(table.column("config_hash"), key))

    def _optional_table(self, name: str, info: RunInfo) -> pa.Table | None:
        if name not in TABLES:
            return None
        try:
            return self._config_rows(self.store.table(name, [info.run_id]), info)
        except StoreError:
            return None

    def push_events(self, run_id: str, topic: str | None = None) -> list[PushMark]:
        """Detected push events of the run (of one wrench ``topic``), when the store has a
        ``push_events`` table with rows for it; an empty list otherwise."""
        table = self._optional_table("push_events", self.run(run_id))
        if table is None:
            return []
        marks = []
        rows = [r for r in table.to_pylist() if topic is None or r.get("topic", topic) == topic]
        for i, row in enumerate(rows):
            def num(key: str, row: Mapping[str, object] = row) -> int | None:
                v = row.get(key)
                return int(v) if isinstance(v, int | float) and np.isfinite(v) else None

            f_max, guess, event = row.get("f_max_n"), row.get("outcome_guess"), num("event")
            marks.append(PushMark(i if event is None else event, num("onset_ns"), num("peak_ns"),
                                  num("end_ns"), float(f_max) if isinstance(f_max, int | float) else None,
                                  guess if isinstance(guess, str) else None))
        return sorted(marks, key=lambda m: (m.onset_ns or 0, m.event))

    def cloud(self, run_id: str, frame: int | None = None, *, max_points: int = 5000) -> CloudFrame:
        """One frame of the run's viewing cloud (default: the first frame with a target obstacle, else
        the first frame), thinned by an even stride to at most ``max_points`` points."""
        info = self.run(run_id)
        clouds = self.store.table("clouds", [run_id]) if info.n_frames else TABLES["clouds"].empty()
        empty = CloudFrame(None, (), None, None, "", "", np.zeros((0, 3), np.float32), np.zeros(0, np.int8),
                           0)
        if clouds.num_rows == 0:
            return empty
        topic = str(sorted(set(clouds.column("topic").to_pylist()))[0])
        clouds = clouds.filter(pc.equal(clouds.column("topic"), topic))
        frames = tuple(int(f) for f in sorted(set(clouds.column("frame_index").to_pylist())))
        obstacles = self._optional_table("obstacles", info)
        obst_rows = [] if obstacles is None else [r for r in obstacles.to_pylist() if r.get("topic") == topic]
        if frame is None:
            targets = sorted(int(r["frame_index"]) for r in obst_rows if r.get("is_target"))
            frame = next((f for f in targets if f in frames), frames[0])
        if frame not in frames:
            raise LabelInputError(f"run {run_id[:12]} has no cloud frame {frame} (frames {frames[0]} to "
                                  f"{frames[-1]})")
        rows = clouds.filter(pc.equal(clouds.column("frame_index"), frame))
        xyz = np.stack([rows.column(c).to_numpy().astype(np.float64) for c in ("x", "y", "z")], axis=1)
        stamp = int(rows.column("stamp_ns")[0].as_py())
        source_frame, parent, matrix = self._frame_of(info, topic, frame)
        xyz = to_parent(xyz, matrix)
        in_frame = [r for r in obst_rows if int(r["frame_index"]) == frame]
        boxes = tuple(Box3(float(r["cx"]), float(r["cy"]), float(r["cz"]), float(r["dx"]), float(r["dy"]),
                           float(r["dz"]), bool(r["is_target"])) for r in in_frame)
        classes = classify_points(xyz, boxes)
        if len(xyz) > max_points:
            keep = np.linspace(0, len(xyz) - 1, max_points).astype(np.int64)
            xyz, classes = xyz[keep], classes[keep]
        keys = ("obstacle", "is_target", *_TARGET_FEATURES)
        summaries = tuple({k: r.get(k) for k in keys} for r in in_frame)
        target = next((s for s in summaries if s.get("is_target")), None)
        return CloudFrame(frame, frames, stamp, topic, parent or source_frame, source_frame,
                          xyz.astype(np.float32), classes, int(rows.num_rows), boxes, target, summaries)

    def _frame_of(self, info: RunInfo, topic: str,
                  frame: int) -> tuple[str, str | None, npt.NDArray[np.float64] | None]:
        """The cloud's frame id, and the parent frame and matrix of a static transform from it."""
        frames = self.store.table("frames", [info.run_id])
        hit = frames.filter(pc.and_(pc.equal(frames.column("topic"), topic),
                                    pc.equal(frames.column("frame_index"), frame)))
        source = str(hit.column("frame_id")[0].as_py()) if hit.num_rows else ""
        if not source:
            return source, None, None
        tf = self.store.table("tf", [info.run_id])
        static = [r for r in tf.to_pylist() if r["static"] and r["child_frame"] == source]
        if not static:
            return source, None, None
        r = static[-1]
        matrix = quaternion_matrix((r["tx"], r["ty"], r["tz"]), (r["qx"], r["qy"], r["qz"], r["qw"]))
        return source, str(r["parent_frame"]), matrix
