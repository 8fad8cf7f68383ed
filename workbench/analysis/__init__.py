"""analysis: datasets from the store, models, evaluation and model files.

:func:`build_dataset` makes the training table (one row per frame: the target obstacle's features,
the run's labels and f_max); :func:`fit_and_evaluate` fits an estimator of :data:`ESTIMATORS` and
measures it on both splits and grouped cross-validation; :func:`save_model` / :func:`load_model`
keep it with its provenance; :func:`predict_frames` scores new frames.
"""

from workbench.analysis.config import DEFAULT_FEATURES, FEATURE_COLUMNS, DatasetConfig, FitConfig, SplitKind
from workbench.analysis.dataset import (
    DATASET_COLUMNS,
    DATASET_VERSION,
    Dataset,
    DatasetFormat,
    build_dataset,
    export_dataset,
    frames_for_prediction,
    read_labels_view,
    resolve_features_hash,
)
from workbench.analysis.estimators import (
    ESTIMATORS,
    VIF_COLLINEAR,
    Coefficient,
    EstimatorSpec,
    coefficients,
    fit_estimator,
    make_estimator,
    predict_normal,
    variance_inflation,
)
from workbench.analysis.evaluate import (
    CvResult,
    Evaluation,
    SplitPrediction,
    SplitResult,
    evaluate_split,
    fit_and_evaluate,
    predict_split,
    score,
)
from workbench.analysis.labels import (
    RunLabel,
    labels_from_name,
    labels_from_truth,
    labels_table,
    resolve_labels,
    truth_sidecar,
)
from workbench.analysis.matrix import Matrices, feature_matrix, matrices, run_groups
from workbench.analysis.metrics import Z68, Z95, decision_metrics, p_pushable, regression_metrics
from workbench.analysis.model import (
    FEATURE_VERSION,
    MODEL_FORMAT,
    MODEL_FORMAT_VERSION,
    PushabilityModel,
    check_features,
    load_model,
    save_model,
)
from workbench.analysis.predict import DECISIONS, PREDICTION_COLUMNS, predict_frames
from workbench.analysis.splits import grouped_folds, split_indices

__all__ = [
    "DATASET_COLUMNS",
    "DATASET_VERSION",
    "DECISIONS",
    "DEFAULT_FEATURES",
    "ESTIMATORS",
    "FEATURE_COLUMNS",
    "FEATURE_VERSION",
    "MODEL_FORMAT",
    "MODEL_FORMAT_VERSION",
    "PREDICTION_COLUMNS",
    "VIF_COLLINEAR",
    "Z68",
    "Z95",
    "Coefficient",
    "CvResult",
    "Dataset",
    "DatasetConfig",
    "DatasetFormat",
    "EstimatorSpec",
    "Evaluation",
    "FitConfig",
    "Matrices",
    "PushabilityModel",
    "RunLabel",
    "SplitKind",
    "SplitPrediction",
    "SplitResult",
    "build_dataset",
    "check_features",
    "coefficients",
    "decision_metrics",
    "evaluate_split",
    "export_dataset",
    "feature_matrix",
    "fit_and_evaluate",
    "fit_estimator",
    "frames_for_prediction",
    "grouped_folds",
    "labels_from_name",
    "labels_from_truth",
    "labels_table",
    "load_model",
    "make_estimator",
    "matrices",
    "p_pushable",
    "predict_frames",
    "predict_normal",
    "predict_split",
    "read_labels_view",
    "regression_metrics",
    "resolve_features_hash",
    "resolve_labels",
    "run_groups",
    "save_model",
    "score",
    "split_indices",
    "truth_sidecar",
    "variance_inflation",
]
