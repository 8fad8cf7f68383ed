"""Predictions for frames: f_max with its standard deviation, P(pushable), the decision, VPP class.

The decision follows the study's visual pre-classification: an obstacle of VPP class ``S`` is not
pushable without interaction (whatever the model says), class ``O`` is an override (the robot
treats it as passable), and for class ``P`` the model decides: pushable when P(f_max <= delta) is
at least ``p_min``. Rows whose features are missing get decision ``unknown`` unless the VPP class
decides.
"""

from __future__ import annotations

from typing import Final

import numpy as np
import pyarrow as pa

from workbench.analysis.matrix import feature_matrix
from workbench.analysis.metrics import p_pushable
from workbench.analysis.model import PushabilityModel

__all__ = ["DECISIONS", "PREDICTION_COLUMNS", "predict_frames"]

DECISIONS: Final = ("pushable", "not_pushable", "override", "unknown")
PREDICTION_COLUMNS: Final = ("run_id", "stamp_ns", "frame_index", "topic", "obstacle", "f_pred_n", "f_std_n",
                             "p_pushable", "delta_n", "vpp_class", "decision", "decision_source", "model_id")


def predict_frames(model: PushabilityModel, frames: pa.Table, *, delta_n: float | None = None,
                   p_min: float | None = None) -> pa.Table:
    """Score every row of ``frames`` (the dataset's key and feature columns plus ``vpp_class``).

    ``delta_n`` / ``p_min`` default to the model's. Returns a table with :data:`PREDICTION_COLUMNS`
    (the ``predictions`` table's columns).
    """
    delta = model.delta_n if delta_n is None else delta_n
    pmin = model.p_min if p_min is None else p_min
    n = frames.num_rows
    x = feature_matrix(frames, model.features)
    ok = np.asarray(np.isfinite(x).all(axis=1), dtype=bool)
    mean = np.full(n, np.nan)
    std = np.full(n, np.nan)
    if ok.any():
        mean[ok], std[ok] = model.predict(x[ok])
    p = np.full(n, np.nan)
    p[ok] = p_pushable(mean[ok], std[ok], delta)
    vpp = (frames.column("vpp_class").to_pylist() if "vpp_class" in frames.column_names else ["P"] * n)
    decision: list[str] = []
    source: list[str] = []
    for i in range(n):
        cls = vpp[i]
        if cls == "S":
            decision.append("not_pushable")
            source.append("vpp_static")
        elif cls == "O":
            decision.append("override")
            source.append("vpp_override")
        elif not ok[i]:
            decision.append("unknown")
            source.append("missing_features")
        else:
            decision.append("pushable" if p[i] >= pmin else "not_pushable")
            source.append("model")
    return pa.table({
        "run_id": frames.column("run_id"),
        "stamp_ns": frames.column("stamp_ns").cast(pa.int64()),
        "frame_index": frames.column("frame_index").cast(pa.int32()),
        "topic": frames.column("topic"),
        "obstacle": frames.column("obstacle").cast(pa.int32()),
        "f_pred_n": pa.array(mean, pa.float64()),
        "f_std_n": pa.array(std, pa.float64()),
        "p_pushable": pa.array(p, pa.float64()),
        "delta_n": pa.array(np.full(n, delta), pa.float64()),
        "vpp_class": pa.array([c if c is not None else "P" for c in vpp], pa.string()),
        "decision": pa.array(decision, pa.string()),
        "decision_source": pa.array(source, pa.string()),
        "model_id": pa.array([model.model_id] * n, pa.string()),
    })
