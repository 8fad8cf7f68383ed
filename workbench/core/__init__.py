"""Core: the error root, declared parameter constraints, config loading, optional-dependency gate."""

from workbench.core.config import (
    SECTIONS,
    config_from_mapping,
    config_hash,
    config_to_dict,
    load_config,
    read_config_file,
)
from workbench.core.deps import DeferredMapping, deferred, require
from workbench.core.errors import (
    AnalysisError,
    BagError,
    ClusterError,
    ConfigError,
    DecodeError,
    FeatureError,
    LabelError,
    ReplayError,
    ReportError,
    SimError,
    StoreError,
    UsageError,
    ViewerError,
    WorkbenchError,
)
from workbench.core.formats import FILE_FORMATS, SUFFIX_FORMATS, format_for, suffix_help
from workbench.core.params import Interval, OneOf, check_param, validate_dataclass

__all__ = [
    "FILE_FORMATS",
    "SECTIONS",
    "SUFFIX_FORMATS",
    "AnalysisError",
    "BagError",
    "ClusterError",
    "ConfigError",
    "DecodeError",
    "DeferredMapping",
    "FeatureError",
    "Interval",
    "LabelError",
    "OneOf",
    "ReplayError",
    "ReportError",
    "SimError",
    "StoreError",
    "UsageError",
    "ViewerError",
    "WorkbenchError",
    "check_param",
    "config_from_mapping",
    "config_hash",
    "config_to_dict",
    "deferred",
    "format_for",
    "load_config",
    "read_config_file",
    "require",
    "suffix_help",
    "validate_dataclass",
]
