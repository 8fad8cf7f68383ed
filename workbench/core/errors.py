"""The error hierarchy: one root, one class per layer.

Messages say what went wrong, with which value, and what to do. Layers chain the cause at their
boundary (``raise StoreError(msg) from err``); the CLI turns any :class:`WorkbenchError` into a
one-line message and an exit status.
"""

from __future__ import annotations

__all__ = [
    "AnalysisError",
    "BagError",
    "ClusterError",
    "ConfigError",
    "DecodeError",
    "FeatureError",
    "LabelError",
    "ReplayError",
    "ReportError",
    "SimError",
    "StoreError",
    "UsageError",
    "ViewerError",
    "WorkbenchError",
]


class WorkbenchError(Exception):
    """Root of every error the workbench raises on purpose.

    ``exit_code`` is the process exit status the CLI uses for it (1 failure, 2 usage error).
    """

    exit_code: int = 1


class UsageError(WorkbenchError):
    """The caller asked for something that cannot be meant (unknown topic, bad flag value)."""

    exit_code = 2


class ConfigError(UsageError):
    """A configuration file or value is invalid."""


class BagError(WorkbenchError):
    """io layer: a bag cannot be opened or read."""


class DecodeError(WorkbenchError):
    """decode layer: a message payload cannot be turned into a typed record."""


class FeatureError(WorkbenchError):
    """features layer: a kernel got input it cannot work on."""


class StoreError(WorkbenchError):
    """store layer: the feature store is missing, damaged, locked or of another version."""


class AnalysisError(WorkbenchError):
    """analysis layer: datasets, models and model files."""


class ReportError(WorkbenchError):
    """report layer."""


class LabelError(WorkbenchError):
    """label layer: bad label values, unknown runs."""


class ReplayError(WorkbenchError):
    """replay layer: the twin cannot be built or run."""


class ClusterError(WorkbenchError):
    """app layer: the Dask cluster cannot be reached, cannot see the store, or lost a task's workers."""


class SimError(WorkbenchError):
    """sim layer: scenes that cannot be built, rocks that do not settle."""


class ViewerError(WorkbenchError):
    """viewer layer: an export for Foxglove or Rerun cannot be written."""
