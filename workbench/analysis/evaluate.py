"""Fit and evaluate: both splits, grouped cross-validation, and the final fit on every row.

:func:`fit_and_evaluate` returns the final Pipeline (fitted on all rows) and an :class:`Evaluation`
whose :meth:`~Evaluation.as_dict` is what ``workbench fit --json`` prints: the headline split's
metrics at the top level, both splits under ``splits``, the folds under ``cv`` (with the pooled
out-of-fold metrics: a fold of one run has no R2 of its own, its frames share one f_max) and the
final model's coefficients. Every split, fold and the pooled CV carry the metrics under the names
of what they count (:func:`score`): ``r2_moved``, ``mae_moved``, ``rmse_moved`` over the ``n_moved``
test rows whose rock moved; ``r2_all``, the ordinary R2 of every test row with a held rock's bound
as its target; ``r2_censored``, ``mae_censored``, ``rmse_censored``, censoring-aware (a held rock
predicted at or above its bound has no error), over every row, ``n_censored`` of them held; the
unqualified ``r2``, ``mae`` and ``rmse`` are the censoring-aware ones, as they always were. A
metric that is not a number a person can read is NaN (``null`` in
JSON) with its reason under ``unavailable``; ``warnings`` holds one line for each reason the numbers
may mean little (:mod:`~workbench.analysis.diagnostics`), the warnings the estimator raised while
fitting among them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from workbench.analysis.config import FitConfig, SplitKind
from workbench.analysis.diagnostics import (
    Adequacy,
    WarningLog,
    adequacy,
    collect_warnings,
    collinearity_warning,
    holdout_warning,
)
from workbench.analysis.estimators import (
    VIF_COLLINEAR,
    Coefficient,
    coefficients,
    fit_estimator,
    predict_normal,
    variance_inflation,
)
from workbench.analysis.matrix import Matrices
from workbench.analysis.metrics import decision_metrics, metric_reasons, p_pushable, regression_metrics
from workbench.analysis.splits import grouped_folds, split_indices
from workbench.core.errors import AnalysisError

__all__ = ["CvResult", "Evaluation", "SplitPrediction", "SplitResult", "evaluate_split", "fit_and_evaluate",
           "predict_split", "score"]

FloatArray = npt.NDArray[np.float64]
_NOTED = ("r2", "mae", "rmse", "coverage_68", "coverage_95", "accuracy", "precision", "recall", "f1")
"""The headline metrics a fit's warnings name when they are not available."""
_HEADLINE = (*_NOTED[:3], "r2_moved", "mae_moved", "rmse_moved", "r2_all", "r2_censored", "mae_censored",
             "rmse_censored", "n_moved", "n_censored", *_NOTED[3:])
"""The headline split's metrics at the top of :meth:`Evaluation.as_dict` (``workbench fit --json``)."""


def score(y: FloatArray, mean: FloatArray, std: FloatArray, config: FitConfig,
          censored: npt.NDArray[np.bool_] | None = None) -> dict[str, float]:
    """Regression, calibration and decision metrics of predictions against ``y`` (``censored`` rows:
    ``y`` is a lower bound): every key of :func:`~workbench.analysis.metrics.regression_metrics`
    (``r2_moved``, ``mae_moved``, ``rmse_moved``, ``n_moved`` on the rows whose rock moved;
    ``r2_all`` the ordinary R2 of every row; ``r2_censored``, ``mae_censored``, ``rmse_censored``
    censoring-aware, which ``r2``, ``mae`` and ``rmse`` are too; ``n_censored``) and of
    :func:`~workbench.analysis.metrics.decision_metrics`."""
    out = regression_metrics(y, mean, std, censored)
    out.update(decision_metrics(y, p_pushable(mean, std, config.delta_n), config.delta_n, config.p_min,
                                censored))
    return out


def _rows(mask: npt.NDArray[np.bool_] | None, idx: npt.NDArray[np.int64]) -> npt.NDArray[np.bool_] | None:
    return None if mask is None else mask[idx]


@dataclass(frozen=True)
class SplitResult:
    """Metrics on the test side of one split (the keys of :func:`score`). ``shared_runs``: runs with
    rows on both sides (0 for the run split; most runs for the random split: the leak).
    ``unavailable``: why each metric that is NaN (not a number a person can read) is not available,
    by name."""

    split: SplitKind
    n_train: int
    n_test: int
    n_train_runs: int
    n_test_runs: int
    shared_runs: int
    metrics: Mapping[str, float]
    unavailable: Mapping[str, str] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"split": self.split, "n_train": self.n_train, "n_test": self.n_test,
                "n_train_runs": self.n_train_runs, "n_test_runs": self.n_test_runs,
                "shared_runs": self.shared_runs, **self.metrics, "unavailable": dict(self.unavailable)}


@dataclass(frozen=True)
class CvResult:
    """Grouped k-fold cross-validation: metrics per fold (each fold's ``fold_unavailable`` reasons),
    their mean and standard deviation over the folds where they are defined (``n_defined`` folds;
    ``unavailable``: why a mean is not), the runs each fold tests (``fold_test_runs``), and the
    ``pooled`` metrics of every row's out-of-fold prediction scored together (defined where a fold of
    one run has no R2 of its own; ``pooled_unavailable`` likewise). Every metric dict has the keys
    of :func:`score` (the folds' mean and std leave out the row counts)."""

    folds: tuple[Mapping[str, float], ...]
    mean: Mapping[str, float]
    std: Mapping[str, float]
    fold_unavailable: tuple[Mapping[str, str], ...] = ()
    n_defined: Mapping[str, int] = field(default_factory=dict)
    unavailable: Mapping[str, str] = field(default_factory=dict)
    fold_test_runs: tuple[int, ...] = ()
    pooled: Mapping[str, float] = field(default_factory=dict)
    pooled_unavailable: Mapping[str, str] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        reasons = self.fold_unavailable or tuple({} for _ in self.folds)
        return {"k": len(self.folds), "mean": dict(self.mean), "std": dict(self.std),
                "n_defined": dict(self.n_defined), "unavailable": dict(self.unavailable),
                "pooled": dict(self.pooled), "pooled_unavailable": dict(self.pooled_unavailable),
                "fold_test_runs": list(self.fold_test_runs),
                "folds": [{**f, "unavailable": dict(r)} for f, r in zip(self.folds, reasons, strict=True)]}


@dataclass(frozen=True)
class Evaluation:
    """Everything measured in one fit (see the module docstring). ``warnings``: one line each on
    why the numbers may mean little (too few runs for the features, few runs held out, collinear
    features, what the estimator warned of while fitting, metrics not available and why);
    ``adequacy``: the counts the first of them is judged on."""

    estimator: str
    features: tuple[str, ...]
    split: SplitKind
    splits: Mapping[SplitKind, SplitResult]
    cv: CvResult | None
    coefficients: Mapping[str, Coefficient]
    intercept_n: float | None
    n_rows: int
    n_runs: int
    n_dropped_rows: int
    delta_n: float
    extra: Mapping[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    adequacy: Adequacy | None = None

    @property
    def headline(self) -> SplitResult:
        return self.splits[self.split]

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: the headline split's numbers at the top level, then the details."""
        head = self.headline
        out: dict[str, Any] = {"split": self.split, "n_train": head.n_train, "n_test": head.n_test}
        out.update({k: _clean(head.metrics[k]) for k in _HEADLINE})
        out["unavailable"] = {k: v for k, v in head.unavailable.items() if k in _HEADLINE}
        out["coefficients"] = {k: {kk: _clean(vv) for kk, vv in c.as_dict().items()}
                               for k, c in self.coefficients.items()}
        out["intercept_n"] = _clean(self.intercept_n)
        out.update({
            "estimator": self.estimator, "features": list(self.features), "delta_n": self.delta_n,
            "n_rows": self.n_rows, "n_runs": self.n_runs, "n_dropped_rows": self.n_dropped_rows,
            "splits": {k: {kk: _clean(vv) for kk, vv in v.as_dict().items()} for k, v in self.splits.items()},
            "cv": None if self.cv is None else _clean_tree(self.cv.as_dict()),
            "warnings": list(self.warnings),
            "adequacy": None if self.adequacy is None else self.adequacy.as_dict(),
        })
        out.update(self.extra)
        return out


_VIF_CAP = 1e15
"""Stands for an infinite variance inflation factor (an exactly collinear or constant feature)."""


def _clean(v: Any) -> Any:
    """NaN and infinities become None (JSON has no NaN)."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _clean_tree(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _clean_tree(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_clean_tree(x) for x in v]
    return _clean(v)


def evaluate_split(kind: SplitKind, data: Matrices, config: FitConfig) -> SplitResult:
    """Fit on the training side of split ``kind`` and score the test side."""
    train, test = split_indices(kind, data.groups, config.test_size, config.seed)
    p = predict_split(data, config, train, test)
    g_train, g_test = set(np.unique(data.groups[train]).tolist()), set(np.unique(data.groups[test]).tolist())
    metrics = score(p.y, p.mean, p.std, config, p.censored)
    return SplitResult(kind, int(train.size), int(test.size), len(g_train), len(g_test),
                       len(g_train & g_test), metrics, metric_reasons(metrics, p.y, p.mean, p.censored))


@dataclass(frozen=True)
class SplitPrediction:
    """The test side of one split predicted by the estimator fitted on its training side.

    ``train`` / ``test``: row indices into the :class:`~workbench.analysis.Matrices` rows; for the
    ``test`` rows, in that order: the target ``y`` (N), ``censored`` (True: ``y`` is a lower bound;
    all False when the data has no outcome) and the predictive ``mean`` and ``std`` (N)."""

    train: npt.NDArray[np.intp]
    test: npt.NDArray[np.intp]
    y: FloatArray
    censored: npt.NDArray[np.bool_]
    mean: FloatArray
    std: FloatArray


def predict_split(data: Matrices, config: FitConfig, train: npt.NDArray[np.intp],
                  test: npt.NDArray[np.intp]) -> SplitPrediction:
    """Fit on rows ``train`` of ``data`` and predict rows ``test``: the fit and the predictions
    :func:`evaluate_split` scores, for ``(train, test)`` from
    :func:`~workbench.analysis.split_indices`."""
    model = fit_estimator(config, data.x[train], data.y[train], _rows(data.censored, train),
                          data.groups[train])
    mean, std = predict_normal(model, data.x[test])
    held = _rows(data.censored, test)
    held = np.zeros(test.size, dtype=bool) if held is None else held
    return SplitPrediction(train, test, data.y[test], held, mean, std)


def _cv(data: Matrices, config: FitConfig, log: WarningLog) -> CvResult | None:
    if config.cv_folds == 0 or np.unique(data.groups).size < 2:
        return None
    folds, reasons, test_runs = [], [], []
    oof_mean = np.full(data.y.size, np.nan)
    oof_std = np.full(data.y.size, np.nan)
    splits = grouped_folds(data.groups, config.cv_folds, config.seed)
    for i, (train, test) in enumerate(splits, start=1):
        with collect_warnings(log, f"CV fold {i} of {len(splits)}"):
            p = predict_split(data, config, train, test)
        oof_mean[test], oof_std[test] = p.mean, p.std
        m = score(p.y, p.mean, p.std, config, p.censored)
        folds.append(m)
        reasons.append(metric_reasons(m, p.y, p.mean, p.censored))
        test_runs.append(int(np.unique(data.groups[test]).size))
    keys = [k for k in folds[0] if k not in ("n", "n_moved", "n_censored")]
    n_defined = {k: sum(math.isfinite(f[k]) for f in folds) for k in keys}
    mean_m = {k: float(np.nanmean([f[k] for f in folds])) if n_defined[k] else math.nan for k in keys}
    std_m = {k: float(np.nanstd([f[k] for f in folds])) if n_defined[k] else math.nan for k in keys}
    held = np.zeros(data.y.size, dtype=bool) if data.censored is None else data.censored
    pooled = score(data.y, oof_mean, oof_std, config, held)
    lo, hi = min(test_runs), max(test_runs)
    runs = f"{lo}" if lo == hi else f"{lo} to {hi}"
    unavailable = {k: (f"defined in none of the {len(folds)} folds, which test {runs} run(s) each (fold 1: "
                       f"{reasons[0].get(k, 'not a number')})"
                       + ("; the pooled out-of-fold value stands in" if math.isfinite(pooled[k]) else ""))
                   for k in keys if not n_defined[k]}
    return CvResult(tuple(folds), mean_m, std_m, tuple(reasons), n_defined, unavailable, tuple(test_runs),
                    pooled, metric_reasons(pooled, data.y, oof_mean, held))


def fit_and_evaluate(data: Matrices, config: FitConfig) -> tuple[Any, Evaluation]:
    """Evaluate both splits and the grouped CV, then fit the final Pipeline on every row; the
    evaluation's ``warnings`` say what the numbers cannot carry (see :class:`Evaluation`)."""
    log = WarningLog()
    splits: dict[SplitKind, SplitResult] = {}
    for kind in (config.split, "random" if config.split == "run" else "run"):
        if kind == "run" and np.unique(data.groups).size < 2:
            continue  # one run only: the run split does not exist; the headline check below says so
        with collect_warnings(log, f"{kind} split"):
            splits[kind] = evaluate_split(kind, data, config)
    if config.split not in splits:
        raise AnalysisError(f"the {config.split} split needs at least 2 runs; the dataset has "
                            f"{np.unique(data.groups).size}")
    cv = _cv(data, config, log)
    with collect_warnings(log, "final fit"):
        final = fit_estimator(config, data.x, data.y, data.censored, data.groups)
    coefs, intercept = coefficients(final, config.features)
    if coefs:
        vif = np.minimum(variance_inflation(data.x), _VIF_CAP)  # finite: JSON (the model file) has no inf
        coefs = {name: dataclasses.replace(c, vif=float(vif[j])) for j, (name, c) in enumerate(coefs.items())}
    enough = adequacy(data, config.features)
    run_split = splits.get("run")
    notes = [enough.warning(),
             holdout_warning(None if run_split is None else run_split.n_test_runs,
                             () if cv is None else cv.fold_test_runs),
             collinearity_warning({n: c.vif for n, c in coefs.items()}, VIF_COLLINEAR),
             *log.lines(), *_metric_notes(splits, cv)]
    evaluation = Evaluation(config.estimator, tuple(config.features), config.split, splits, cv, coefs,
                            intercept, int(data.x.shape[0]), int(np.unique(data.groups).size),
                            data.n_dropped, config.delta_n, warnings=tuple(n for n in notes if n),
                            adequacy=enough)
    return final, evaluation


def _metric_notes(splits: Mapping[SplitKind, SplitResult], cv: CvResult | None) -> list[str]:
    """One line per split (and for the CV) naming the headline metrics that are not available and why."""
    out = []
    for kind, s in splits.items():
        out += _reason_lines(f"{kind} split", s.unavailable)
    if cv is not None:
        out += _reason_lines(f"grouped {len(cv.folds)}-fold CV", cv.unavailable)
        for k in _NOTED:
            if 0 < cv.n_defined.get(k, 0) < len(cv.folds):
                i, why = next((i, r[k]) for i, r in enumerate(cv.fold_unavailable, start=1) if k in r)
                out.append(f"grouped {len(cv.folds)}-fold CV: {_LABELS.get(k, k)} is the mean of the "
                           f"{cv.n_defined[k]} of {len(cv.folds)} folds where it is defined "
                           f"(fold {i}: {why})")
        out += _reason_lines(f"grouped {len(cv.folds)}-fold CV, pooled out-of-fold", cv.pooled_unavailable)
    return out


def _reason_lines(what: str, unavailable: Mapping[str, str]) -> list[str]:
    by_reason: dict[str, list[str]] = {}
    for k in _NOTED:
        if k in unavailable:
            by_reason.setdefault(unavailable[k], []).append(_LABELS.get(k, k))
    return [f"{what}: {', '.join(ks)} not available: {why}" for why, ks in by_reason.items()]


_LABELS = {"r2": "R2", "mae": "MAE", "rmse": "RMSE", "coverage_68": "coverage 68",
           "coverage_95": "coverage 95"}
