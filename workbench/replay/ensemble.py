"""Ensemble replay: K twins of one logged push, each with its uncertain inputs drawn from what is known.

A push whose rock slides or tips is chaotic (issue 8: a twin started in the last digits off drifts
apart by 1 N within 2 s), so one deterministic twin cannot reproduce it trace by trace. An ensemble
asks instead whether the log is a plausible member: :func:`replay_ensemble` draws K members
(:func:`draw_members`: friction and mass from :class:`~workbench.replay.params.EnsemblePriors`, the
initial rock pose within the perception's or the sidecar's uncertainty), replays each against the
same command rebuilt from the logged poses, and summarises them with
:func:`~workbench.replay.band.ensemble_summary` (band, coverage, p_moved, CRPS, median member).

The K twins share one compiled model: the rock's shape and the ground do not change between members,
so each member resets the model's data (:meth:`~workbench.twin.PushTwin.reset`) and sets its friction
(the contact pair's coefficients, switched every step anyway) and mass (``body_mass`` and the inertia
scaled with it, then ``mj_setConst``: traces agree with a model compiled with that mass to 1e-11 N)
instead of compiling the scene again (about 0.2 to 0.4 s per member saved).

Deterministic for a given case, parameters, K and seed: each run draws from its own stream
(``SeedSequence([seed, crc32(run_id)])``), so a run's members do not depend on which other runs
replay or on the worker that replays it.
"""

from __future__ import annotations

import math
import time
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from workbench.core import ReplayError, SimError
from workbench.decode import matrix_to_quaternion, quaternion_to_matrix
from workbench.replay.band import ensemble_summary
from workbench.replay.command import PushCommand
from workbench.replay.compare import ForceComparison
from workbench.replay.params import NOMINAL_PRIORS, EnsemblePriors, ReplayParams
from workbench.replay.scene import TwinSpec
from workbench.replay.session import (
    ReplayCase,
    ReplayOutcome,
    compare_push,
    drive_push,
    outcome_maker,
    prepare_twin,
    push_command,
    unsettled_message,
)
from workbench.twin import PushTwin

__all__ = ["Member", "MemberRun", "draw_members", "member_rng", "replay_ensemble", "run_members"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Member:
    """One twin of an ensemble: its draw ``index``, rock-ground friction, rock mass (kg) and the
    rock's initial pose (``position_m`` (3,), ``quat_xyzw`` (4,)) in the twin's world."""

    index: int
    mu_static: float
    mu_kinetic: float
    mass_kg: float
    position_m: FloatArray
    quat_xyzw: FloatArray


def member_rng(seed: int, run_id: str) -> np.random.Generator:
    """The random stream of one run's ensemble (independent of the other runs)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(run_id.encode("utf-8"))]))


def _rotation_about(axis: FloatArray, angle: float) -> FloatArray:
    a = axis / np.linalg.norm(axis)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.asarray(np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k), dtype=np.float64)


def _plane_basis(normal: FloatArray) -> tuple[FloatArray, FloatArray]:
    n = normal / np.linalg.norm(normal)
    u = np.cross(n, [0.0, 1.0, 0.0]) if abs(n[1]) < 0.9 else np.cross(n, [1.0, 0.0, 0.0])
    u = -u / np.linalg.norm(u) if u[0] < 0 else u / np.linalg.norm(u)
    return u, np.cross(n, u)


def draw_members(
    spec: TwinSpec, params: ReplayParams, priors: EnsemblePriors, k: int, rng: np.random.Generator
) -> list[Member]:
    """``k`` members around ``spec`` and ``params``: friction factor and mass factor lognormal about 1,
    the rock's centre shifted in the ground plane and turned about the ground normal (cloud twins:
    the perception's uncertainty; truth twins: the solver's, see :class:`EnsemblePriors`)."""
    if k < 1:
        raise ReplayError(f"an ensemble needs at least one twin; got {k}")
    cloud = spec.source == "cloud"
    pos_sigma = priors.cloud_position_sigma_m if cloud else priors.truth_position_sigma_m
    yaw_sigma = priors.cloud_yaw_sigma_rad if cloud else priors.truth_yaw_sigma_rad
    mass_sigma = priors.size_class_mass_sigma if spec.mass_source == "size_class" else priors.mass_sigma
    # One block of draws, column by column: member i's values do not depend on k.
    z = rng.standard_normal((k, 5))
    u, v = _plane_basis(spec.normal)
    r0 = quaternion_to_matrix(spec.quat_xyzw)
    p = params.physics
    members = []
    for i in range(k):
        f_mu = math.exp(priors.mu_sigma * z[i, 0])
        f_mass = math.exp(mass_sigma * z[i, 1])
        shift = pos_sigma * (z[i, 2] * u + z[i, 3] * v)
        turn = _rotation_about(spec.normal, yaw_sigma * z[i, 4])
        members.append(Member(
            index=i,
            mu_static=min(p.mu_static * f_mu, 3.0),
            mu_kinetic=min(p.mu_kinetic * f_mu, 3.0),
            mass_kg=spec.rock.mass_kg * f_mass,
            position_m=np.asarray(spec.position_m, dtype=np.float64) + shift,
            quat_xyzw=(np.asarray(matrix_to_quaternion(turn @ r0), dtype=np.float64) if yaw_sigma > 0
                       else np.asarray(spec.quat_xyzw, dtype=np.float64)),
        ))
    return members


@dataclass
class MemberRun:
    """The members of one ensemble that replayed: their comparisons with the log, whether each
    rock moved and how far (m), their draw indices, the members left out (status, message) and the
    command they were driven with (rebuilt once from the logged poses, else the last member's)."""

    comparisons: list[ForceComparison]
    moved: list[bool]
    displacement_m: list[float]
    indices: list[int]
    problems: list[tuple[str, str]]
    command: PushCommand | None


def run_members(case: ReplayCase, spec: TwinSpec, params: ReplayParams,
                members: Sequence[Member]) -> MemberRun:
    """Replay ``members`` of ``case``'s twin ``spec`` in one compiled model (see the module's
    docstring); raises :class:`~workbench.core.SimError` when the model itself fails."""
    run = MemberRun([], [], [], [], [], None)
    with PushTwin(spec.ground, spec.rock, params.physics, params.arm) as twin:
        for m in members:
            twin.reset()
            twin.set_friction(m.mu_static, m.mu_kinetic)
            twin.set_rock_mass(m.mass_kg)
            twin.place_rock(m.position_m, m.quat_xyzw)
            if spec.source == "cloud" and not twin.settle().settled:
                run.problems.append(("unsettled", unsettled_message(case, params)))
                continue
            # Rebuilt from the logged poses it is the same for every member; the predetermined
            # push is placed by each member's settled rock.
            if run.command is None or run.command.source != "poses":
                run.command = push_command(case.log, spec, twin, params)
            try:
                trace, d = drive_push(twin, run.command)
                comp = compare_push(case.log, run.command, trace, params)
            except (ReplayError, SimError) as err:
                run.problems.append(("failed", f"run {case.run_id}: member {m.index}: {err}"))
                continue
            run.comparisons.append(comp)
            run.displacement_m.append(d)
            run.moved.append(d > params.arm.moved_threshold_m)
            run.indices.append(m.index)
    return run


def replay_ensemble(
    case: ReplayCase,
    params: ReplayParams,
    k: int,
    *,
    seed: int = 0,
    priors: EnsemblePriors = NOMINAL_PRIORS,
) -> ReplayOutcome:
    """Replay ``case`` with ``k`` twins drawn from ``priors`` about ``params``; never raises for a run
    it cannot replay (as :func:`~workbench.replay.replay_case`).

    The outcome's single-twin fields (``comparison``, ``moved_sim``, ``displacement_m``) are the
    median member's (:func:`~workbench.replay.band.medoid_member`), ``mass_kg`` and ``mu`` the
    nominal ones; ``ensemble`` holds the distribution-level metrics and the band. Members whose rock
    does not settle or whose push cannot be compared are left out (``notes`` counts them); when none
    is left the outcome is the first member's failure."""
    out = outcome_maker(case, time.perf_counter())
    prep = prepare_twin(case, params, out)
    if isinstance(prep, ReplayOutcome):
        return prep
    spec, info = prep
    members = draw_members(spec, params, priors, k, member_rng(seed, case.run_id))
    try:
        run = run_members(case, spec, params, members)
    except SimError as err:
        return out("failed", f"run {case.run_id}: {err}", **info)
    comps, moved, disp, used, problems, command = (run.comparisons, run.moved, run.displacement_m,
                                                    run.indices, run.problems, run.command)
    if not comps:
        status, message = problems[0]
        return out(status, message, **info)
    try:
        summary = ensemble_summary(comps, moved, params, k_drawn=k, seed=seed, indices=used)
    except ReplayError as err:
        return out("failed", f"run {case.run_id}: {err}", **info)
    j = used.index(summary.median_member)
    notes = _notes(problems, k)
    return out("ok", "", comparison=comps[j], moved_sim=moved[j], displacement_m=disp[j],
               command_source=command.source if command else None, ensemble=summary, notes=notes, **info)


def _notes(problems: Sequence[tuple[str, str]], k: int) -> tuple[str, ...]:
    if not problems:
        return ()
    kinds = sorted({s for s, _ in problems})
    return (f"{len(problems)} of {k} ensemble twins left out ({', '.join(kinds)}): {problems[0][1]}",)
