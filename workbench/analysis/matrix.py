"""Feature matrices from dataset tables: float64 arrays in the order of a feature list."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pyarrow as pa

from workbench.core.errors import AnalysisError

__all__ = ["Matrices", "feature_matrix", "matrices", "run_groups"]

FloatArray = npt.NDArray[np.float64]


def feature_matrix(table: pa.Table, features: Sequence[str]) -> FloatArray:
    """The (n, d) float64 matrix of ``features`` (columns of ``table``; nulls become NaN)."""
    missing = [f for f in features if f not in table.column_names]
    if missing:
        raise AnalysisError(f"the table has no feature column {missing[0]!r} (columns: "
                            f"{', '.join(table.column_names)})")
    n = table.num_rows
    out = np.empty((n, len(features)), dtype=np.float64)
    for j, name in enumerate(features):
        col = table.column(name).cast(pa.float64())
        out[:, j] = col.to_numpy(zero_copy_only=False) if n else np.empty(0)
    return out


def run_groups(table: pa.Table) -> npt.NDArray[np.int64]:
    """Integer group codes of the ``run_id`` column (rows of one run share a code)."""
    ids = table.column("run_id").combine_chunks().dictionary_encode()
    return np.asarray(ids.indices.to_numpy(zero_copy_only=False), dtype=np.int64)


@dataclass(frozen=True)
class Matrices:
    """Features ``x`` (n, d), target ``y`` (n,), ``groups`` (n,) run codes, for the rows whose
    features and target are finite; ``kept`` (n_table,) marks those rows of the table.
    ``censored`` (n,) marks rows whose target is a lower bound: runs whose outcome is
    ``not_moved`` (the rock held, so it needs at least the peak the arm reached); None when the
    table has no outcome column."""

    x: FloatArray
    y: FloatArray
    groups: npt.NDArray[np.int64]
    kept: npt.NDArray[np.bool_]
    censored: npt.NDArray[np.bool_] | None = None

    @property
    def n_dropped(self) -> int:
        return int((~self.kept).sum())


def matrices(table: pa.Table, features: Sequence[str], target: str) -> Matrices:
    """Feature matrix, target, run groups and censoring of a dataset table, rows with NaN left out."""
    x = feature_matrix(table, features)
    y = feature_matrix(table, [target])[:, 0]
    kept = np.isfinite(x).all(axis=1) & np.isfinite(y)
    groups = run_groups(table) if table.num_rows else np.empty(0, dtype=np.int64)
    censored = None
    if "outcome" in table.column_names:
        outcome = table.column("outcome").to_pylist()
        censored = np.array([o == "not_moved" for o in outcome], dtype=bool)[kept]
    return Matrices(x[kept], y[kept], groups[kept], kept, censored)
