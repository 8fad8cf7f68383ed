"""Configs of the dataset and the model fit: frozen dataclasses with the study's defaults in one place.

TOML sections (all optional)::

    [push]                      # workbench.features.PushConfig: how the label f_max is measured
    smooth_s = 0.02

    [dataset]
    features_hash = "0123456789abcdef"

    [model]
    estimator = "censored_bayes"
    features = ["cx", "cy", "cz", "volume_m3", "shape_score", "theta_rad"]
    split = "run"
    delta_n = 20.0
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final, Literal

from workbench.core.errors import ConfigError
from workbench.core.params import Interval, OneOf, validate_dataclass
from workbench.features.push import PushConfig

__all__ = ["DEFAULT_FEATURES", "FEATURE_COLUMNS", "DatasetConfig", "FitConfig", "SplitKind", "Target"]

SplitKind = Literal["run", "random"]
Target = Literal["f_max_n", "f_max_raw_n"]

FEATURE_COLUMNS: Final[tuple[str, ...]] = (
    "cx", "cy", "cz", "dx", "dy", "dz", "volume_m3", "shape_rms", "shape_score", "n_points", "n_surface",
    "nx", "ny", "nz", "theta_rad", "slope_rad", "g",
)
"""Numeric obstacle features the dataset carries (columns of the ``obstacles`` table)."""

DEFAULT_FEATURES: Final[tuple[str, ...]] = ("cx", "cy", "cz", "volume_m3", "shape_score", "theta_rad")
"""The study's model inputs with rock size entered once: position, volume, shape and theta (the
slope along the approach). The study's record also held the box dimensions, and the dataset has
them with the mean surface normal and ``slope_rad``; add them in ``[model] features``. They are
left out of the default because they are functions of the same few quantities: volume is their
product (variance inflation 10 to 20 against them) and theta a function of the normal (about 1e5),
so with them how the size or the slope effect is shared out, and the sign of volume's coefficient,
is not determined by the data (measured: volume -6 and -8 N per sd on two of four 36-run simulated
campaigns with the dimensions in, +41 to +74 on all four without)."""


@dataclass(frozen=True)
class DatasetConfig:
    """How the training table is built.

    ``features_hash``: the feature config whose ``obstacles`` rows are used (None: the only one in
    the store, or the one most runs were ingested with). ``push``: the push-detector config whose
    ``push_events`` give each run's f_max.
    """

    features_hash: str | None = None
    push: PushConfig = field(default_factory=PushConfig)


ESTIMATOR_NAMES: Final = ("censored_bayes", "bayesian_ridge", "gaussian_process")
"""The estimators ``model.estimator`` may name (each built by :data:`workbench.analysis.ESTIMATORS`,
which holds exactly these)."""

_MODEL_CONSTRAINTS: dict[str, Interval | OneOf] = {
    "split": OneOf(("run", "random")),
    "target": OneOf(("f_max_n", "f_max_raw_n")),
    "test_size": Interval(float, 0, 1, closed="neither"),
    "seed": Interval(int, 0, 2**32 - 1),
    "cv_folds": Interval(int, 0, 100),
    "delta_n": Interval(float, 0, None, closed="neither"),
    "p_min": Interval(float, 0, 1, closed="neither"),
    "max_gp_samples": Interval(int, 10, None),
}


@dataclass(frozen=True)
class FitConfig:
    """The model and its evaluation.

    ``estimator``: a name of :data:`workbench.analysis.ESTIMATORS`: ``censored_bayes`` (the default: the
    study's Bayesian linear model, with runs whose rock held as lower bounds of the force it needs and
    its uncertainty measured over runs, not frames: a run's frames are not independent samples),
    ``bayesian_ridge`` (the study's, every peak an exact target, every frame an independent sample) or
    ``gaussian_process``. ``split``: the
    split whose metrics are the headline (``run``: grouped by run, the default; ``random``: the study's
    frame shuffle, which leaks); both are always computed, plus ``cv_folds``-fold grouped
    cross-validation (0 turns it off). ``test_size`` is a share of frames (``random``) or of runs
    (``run``). ``delta_n``: the force limit; an obstacle is pushable when P(f_max <= delta_n) >=
    ``p_min``. ``max_gp_samples``: the Gaussian process trains on at most that many rows (drawn at
    random; its cost grows with the cube). The saved model is fitted on every row of the dataset after
    the evaluation.
    """

    estimator: str = "censored_bayes"
    features: tuple[str, ...] = DEFAULT_FEATURES
    target: Target = "f_max_n"
    split: SplitKind = "run"
    test_size: float = 0.3
    seed: int = 0
    cv_folds: int = 5
    delta_n: float = 20.0
    p_min: float = 0.5
    max_gp_samples: int = 2000

    def __post_init__(self) -> None:
        validate_dataclass(self, _MODEL_CONSTRAINTS, prefix="model.")
        if not self.features:
            raise ConfigError("'model.features' must name at least one feature")
        unknown = [f for f in self.features if f not in FEATURE_COLUMNS]
        if unknown:
            raise ConfigError(f"'model.features' has unknown feature {unknown[0]!r} (features: "
                              f"{', '.join(FEATURE_COLUMNS)})")
        if len(set(self.features)) != len(self.features):
            raise ConfigError(f"'model.features' names a feature twice: {list(self.features)!r}")
        if self.estimator not in ESTIMATOR_NAMES:
            raise ConfigError(f"'model.estimator' must be one of {', '.join(map(repr, ESTIMATOR_NAMES))}; "
                              f"got {self.estimator!r}")
        if self.cv_folds == 1:
            raise ConfigError("'model.cv_folds' must be 0 (off) or at least 2; got 1")
