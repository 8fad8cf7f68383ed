"""replay: replay a logged push against a MuJoCo twin built from the log, compare, calibrate.

Library API (``workbench replay`` wraps it through :mod:`workbench.app.replay`):

- :class:`ReplayParams` (:func:`load_params`, :func:`write_params`, :func:`params_hash`): the twin's
  parameters the log does not show, with documented nominal values; its ``physics`` and ``arm`` are
  :mod:`workbench.twin`'s classes, the simulator's names;
- :func:`twin_from_truth` / :func:`twin_from_cloud` -> :class:`TwinSpec`: the twin's scene;
- :func:`command_from_poses` / :func:`predetermined_command` -> :class:`PushCommand`: the push,
  never re-planned from the twin;
- :func:`compare_forces` -> :class:`ForceComparison`: tare, onset, lag, RMSE, peak, plateau;
- :func:`replay_case` ``(ReplayCase, ReplayParams) -> ReplayOutcome``: one replay, never raising
  for a run it cannot replay;
- :func:`replay_ensemble` ``(ReplayCase, ReplayParams, k, seed=...) -> ReplayOutcome``: K twins
  drawn from :class:`EnsemblePriors` (:func:`draw_members`) sharing one compiled model; the
  outcome's ``ensemble`` (:class:`EnsembleSummary`) holds the band, its coverage, ``p_moved`` and
  the CRPS (:func:`crps`) of the logged peak and plateau;
- :func:`calibrate` -> :class:`CalibrationResult`: bounded fit of chosen parameters.

The twin itself (scene, rock, :class:`~workbench.twin.PushTwin`) is :mod:`workbench.twin`; a replay
never imports the simulator.
"""

from workbench.replay.band import (
    BAND_QUANTILES,
    EnsembleSummary,
    crps,
    ensemble_summary,
    median_member,
    medoid_member,
)
from workbench.replay.calibrate import CalibrationResult, CalibrationStep, Evaluator, calibrate, mean_error
from workbench.replay.command import (
    CommandSource,
    PushCommand,
    command_from_poses,
    predetermined_command,
)
from workbench.replay.compare import (
    ForceComparison,
    compare_forces,
    moving_average,
    plateau_force,
    tare_onset,
)
from workbench.replay.ensemble import Member, draw_members, member_rng, replay_ensemble
from workbench.replay.likelihood import (
    LIKELIHOOD_FLOOR_N,
    LikelihoodEvaluator,
    LikelihoodStep,
    Posterior,
    RunLikelihood,
    calibrate_likelihood,
    ensemble_loglik,
)
from workbench.replay.params import (
    CALIBRATABLE,
    LEGACY_KEYS,
    NOMINAL_PHYSICS,
    NOMINAL_PRIORS,
    NOMINAL_ROCK_MASSES,
    NOMINAL_SIZE_CLASSES,
    EnsemblePriors,
    ReplayParams,
    SizeClass,
    calibration_names,
    load_params,
    load_priors,
    params_hash,
    write_params,
)
from workbench.replay.scene import (
    MassSource,
    TwinSource,
    TwinSpec,
    fit_local_plane,
    rock_mass,
    twin_from_cloud,
    twin_from_truth,
)
from workbench.replay.session import (
    CloudView,
    PushLog,
    ReplayCase,
    ReplayOutcome,
    ReplayStatus,
    build_twin,
    replay_case,
)

__all__ = [
    "BAND_QUANTILES",
    "CALIBRATABLE",
    "LEGACY_KEYS",
    "LIKELIHOOD_FLOOR_N",
    "NOMINAL_PHYSICS",
    "NOMINAL_PRIORS",
    "NOMINAL_ROCK_MASSES",
    "NOMINAL_SIZE_CLASSES",
    "CalibrationResult",
    "CalibrationStep",
    "CloudView",
    "CommandSource",
    "EnsemblePriors",
    "EnsembleSummary",
    "Evaluator",
    "ForceComparison",
    "LikelihoodEvaluator",
    "LikelihoodStep",
    "MassSource",
    "Member",
    "Posterior",
    "PushCommand",
    "PushLog",
    "ReplayCase",
    "ReplayOutcome",
    "ReplayParams",
    "ReplayStatus",
    "RunLikelihood",
    "SizeClass",
    "TwinSource",
    "TwinSpec",
    "build_twin",
    "calibrate",
    "calibrate_likelihood",
    "calibration_names",
    "command_from_poses",
    "compare_forces",
    "crps",
    "draw_members",
    "ensemble_loglik",
    "ensemble_summary",
    "fit_local_plane",
    "load_params",
    "load_priors",
    "mean_error",
    "median_member",
    "medoid_member",
    "member_rng",
    "moving_average",
    "params_hash",
    "plateau_force",
    "predetermined_command",
    "replay_case",
    "replay_ensemble",
    "rock_mass",
    "tare_onset",
    "twin_from_cloud",
    "twin_from_truth",
    "write_params",
]
