"""One replay: build the twin a case describes, settle it, drive the logged push, compare.

A :class:`ReplayCase` holds plain data taken from a run (the app gathers it from the store and the
bag): the F/T samples, the end-effector poses when logged, and either the truth sidecar (with the
simulated terrain it records, which the app generates again) or the perceived frame the twin is
built from. :func:`replay_case` never raises for a run it cannot
replay; it returns a :class:`ReplayOutcome` whose ``status`` says why (``no_wrench``,
``no_target``, ``unsettled``, ``failed``), so the other runs still replay.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from workbench.core import ReplayError, SimError
from workbench.replay.band import EnsembleSummary
from workbench.replay.command import PushCommand, command_from_poses, predetermined_command
from workbench.replay.compare import ForceComparison, compare_forces, tare_onset
from workbench.replay.params import ReplayParams
from workbench.replay.scene import TwinSource, TwinSpec, twin_from_cloud, twin_from_truth
from workbench.twin import HeightMap, PushTrace, PushTwin

__all__ = ["CloudView", "PushLog", "ReplayCase", "ReplayOutcome", "ReplayStatus", "build_twin",
           "compare_push", "drive_push", "outcome_maker", "prepare_twin", "push_command", "replay_case",
           "unsettled_message"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
ReplayStatus = Literal["ok", "no_wrench", "no_target", "unsettled", "failed"]


@dataclass(frozen=True)
class PushLog:
    """A run's logged push: F/T samples ``wrench_ns`` (n,), ``force_n`` (n, 3) in the tool frame (x the
    push axis, z the ground normal); the tool's poses ``pose_ns`` (m,), ``pose_m`` (m, 3),
    ``pose_quat_xyzw`` (m, 4) in the robot frame (None when not logged); ``moved``: the logged outcome
    (label or ground truth; None when unknown)."""

    wrench_ns: IntArray
    force_n: FloatArray
    pose_ns: IntArray | None = None
    pose_m: FloatArray | None = None
    pose_quat_xyzw: FloatArray | None = None
    moved: bool | None = None


@dataclass(frozen=True)
class CloudView:
    """The perceived frame a cloud twin is built from: ``points_m`` (n, 3) in the robot frame, the
    per-point ``labels`` (n,), the ``target`` obstacle id (None: no target), the run's rock label and
    the truth sidecar's mass (both optional)."""

    points_m: FloatArray
    labels: npt.NDArray[np.int32]
    target: int | None
    rock_label: str | None = None
    truth_mass_kg: float | None = None


@dataclass(frozen=True)
class ReplayCase:
    """Everything one replay needs: the run id, the twin's source and the data for it, the log.

    A truth twin needs the ``truth`` sidecar and the simulated ``terrain`` it records
    (the app makes it again with the simulator); a cloud twin needs the ``cloud``."""

    run_id: str
    source: TwinSource
    log: PushLog
    truth: Mapping[str, Any] | None = None
    cloud: CloudView | None = None
    terrain: HeightMap | None = None


@dataclass(frozen=True)
class ReplayOutcome:
    """Result of :func:`replay_case`: status and message, the comparison (None unless ``ok``), the
    twin's moved verdict and its parameters, and the wall time; an ensemble replay's ``ensemble``
    summary (None for one twin), whose median member gives ``comparison`` and the moved verdict."""

    run_id: str
    source: TwinSource
    status: ReplayStatus
    message: str
    comparison: ForceComparison | None = None
    moved_log: bool | None = None
    moved_sim: bool | None = None
    displacement_m: float | None = None
    mass_kg: float | None = None
    mass_source: str | None = None
    mu: float | None = None
    slope_rad: float | None = None
    command_source: str | None = None
    seconds: float = 0.0
    notes: tuple[str, ...] = field(default_factory=tuple)
    ensemble: EnsembleSummary | None = None


def build_twin(case: ReplayCase, params: ReplayParams) -> TwinSpec:
    """The case's twin spec; raises :class:`ReplayError` when its source is missing or unusable."""
    if case.source == "truth":
        if case.truth is None:
            raise ReplayError(
                f"run {case.run_id}: no truth sidecar beside its bag; replay it without --truth"
            )
        if case.terrain is None:
            raise ReplayError(
                f"run {case.run_id}: the terrain its truth sidecar records could not be made again "
                "(the sidecar must come from the simulator); replay it without --truth"
            )
        return twin_from_truth(case.truth, case.terrain, params)
    cloud = case.cloud
    if cloud is None or cloud.target is None:
        raise ReplayError(
            f"run {case.run_id}: no frame with a target obstacle; the twin needs the rock's points"
        )
    return twin_from_cloud(
        cloud.points_m,
        cloud.labels,
        cloud.target,
        params,
        label=cloud.rock_label,
        truth_mass_kg=cloud.truth_mass_kg,
    )


def _heading_in_world(spec: TwinSpec) -> float:
    fwd = spec.world_from_base[:3, 0]
    return float(np.arctan2(fwd[1], fwd[0]))


def outcome_maker(case: ReplayCase, t0: float) -> Callable[..., ReplayOutcome]:
    """``out(status, message, **fields)``: the case's outcome, timed from ``t0`` (perf_counter)."""

    def out(status: ReplayStatus, message: str, **kw: Any) -> ReplayOutcome:
        return ReplayOutcome(case.run_id, case.source, status, message, moved_log=case.log.moved,
                             seconds=time.perf_counter() - t0, **kw)

    return out


def prepare_twin(case: ReplayCase, params: ReplayParams, out: Callable[..., ReplayOutcome]
                 ) -> tuple[TwinSpec, dict[str, Any]] | ReplayOutcome:
    """The case's twin spec and the outcome fields it fixes, or the outcome saying why there is none
    (``no_wrench``, ``no_target``, ``failed``)."""
    if case.log.wrench_ns.size < 10:
        return out(
            "no_wrench",
            f"run {case.run_id}: no force-torque samples (no wrench topic); nothing to compare the twin with",
        )
    if case.source == "cloud" and (case.cloud is None or case.cloud.target is None):
        return out(
            "no_target",
            f"run {case.run_id}: no perceived frame has a target obstacle; the twin needs the rock's points",
        )
    try:
        spec = build_twin(case, params)
    except ReplayError as err:
        return out("failed", str(err))
    info: dict[str, Any] = {
        "mass_kg": spec.rock.mass_kg,
        "mass_source": spec.mass_source,
        "mu": params.physics.mu_static,
        "slope_rad": spec.slope_rad,
    }
    return spec, info


def replay_case(case: ReplayCase, params: ReplayParams) -> ReplayOutcome:
    """Replay one case with ``params``; deterministic for a given case and parameter set."""
    out = outcome_maker(case, time.perf_counter())
    log = case.log
    prep = prepare_twin(case, params, out)
    if isinstance(prep, ReplayOutcome):
        return prep
    spec, info = prep
    try:
        with PushTwin(spec.ground, spec.rock, params.physics, params.arm) as twin:
            twin.place_rock(spec.position_m, spec.quat_xyzw)
            # A truth twin starts from the simulator's settled pose; a cloud twin must come to rest.
            settle = twin.settle() if spec.source == "cloud" else None
            if settle is not None and not settle.settled:
                return out("unsettled", unsettled_message(case, params), **info)
            command = push_command(log, spec, twin, params)
            trace, displacement = drive_push(twin, command)
    except SimError as err:
        return out("failed", f"run {case.run_id}: {err}", **info)
    info["command_source"] = command.source
    moved = {"moved_sim": displacement > params.arm.moved_threshold_m, "displacement_m": displacement}
    try:
        comp = compare_push(log, command, trace, params)
    except ReplayError as err:
        return out("failed", f"run {case.run_id}: {err}", **moved, **info)
    return out("ok", "", comparison=comp, **moved, **info)


def unsettled_message(case: ReplayCase, params: ReplayParams) -> str:
    """Why a cloud twin's rock was not replayed: it did not come to rest."""
    return (f"run {case.run_id}: the twin's rock did not come to rest within "
            f"{params.physics.settle_timeout_s} s ('replay.physics.settle_timeout_s'); its shape or "
            "ground is not stable")


def push_command(log: PushLog, spec: TwinSpec, twin: PushTwin, params: ReplayParams) -> PushCommand:
    """The push to replay: rebuilt from the logged poses when there are any, else the predetermined
    push placed by the twin's (settled) rock."""
    if log.pose_ns is not None and log.pose_m is not None and log.pose_quat_xyzw is not None \
            and log.pose_ns.size >= 2:
        return command_from_poses(log.pose_ns, log.pose_m, log.pose_quat_xyzw, spec.world_from_base,
                                  log.wrench_ns, log.force_n, params)
    return predetermined_command(twin, spec.normal, _heading_in_world(spec), params)


def drive_push(twin: PushTwin, command: PushCommand) -> tuple[PushTrace, float]:
    """Place the arm and push; (the trace at every step, how far the rock's centre moved (m))."""
    twin.place_arm(command.frame)
    start_pos, _ = twin.rock_pose()
    trace = twin.push(command.targets_m, record_every=1, force_only=True)
    end_pos, _ = twin.rock_pose()
    return trace, float(np.linalg.norm(end_pos - start_pos))


def compare_push(
    log: PushLog, command: PushCommand, trace: PushTrace, params: ReplayParams
) -> ForceComparison:
    """The twin's push-axis and normal force against the log's (raises :class:`ReplayError` when
    they cannot be compared)."""
    sim_ns = command.start_ns + np.rint(trace.time_s * 1e9).astype(np.int64)
    sim_f = trace.force_n[:, [0, 2]]
    start_ns, start_sim = _windows(command, log, sim_ns, sim_f, params)
    return compare_forces(log.wrench_ns, log.force_n[:, [0, 2]], sim_ns, sim_f, start_ns, params,
                          start_sim_ns=start_sim)


def _windows(
    command: PushCommand, log: PushLog, sim_ns: IntArray, sim_f: FloatArray, params: ReplayParams
) -> tuple[int, int]:
    """Start of the tare windows (log clock, twin clock)."""
    if command.source == "poses":
        return command.start_ns, command.start_ns
    # No logged trajectory: the twin's clock starts at 0; place the log's window by the onsets.
    _, _, on_sim = tare_onset(sim_ns, sim_f, int(sim_ns[0]), params)
    first = int(log.wrench_ns[0])
    _, _, on_log = tare_onset(log.wrench_ns, log.force_n[:, [0, 2]], first, params)
    if on_sim is None or on_log is None:
        return first, int(sim_ns[0])
    return max(first, on_log - (on_sim - int(sim_ns[0]))), int(sim_ns[0])
