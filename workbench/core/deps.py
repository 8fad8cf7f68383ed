"""Optional-dependency gate: import heavy or optional packages with a clear error when missing."""

from __future__ import annotations

import importlib
from types import ModuleType

from workbench.core.errors import WorkbenchError

__all__ = ["require"]


def require(module: str, purpose: str) -> ModuleType:
    """Import ``module`` or raise a :class:`WorkbenchError` that says what needs it and how to fix it."""
    try:
        return importlib.import_module(module)
    except ImportError as err:
        msg = (f"{module} is needed for {purpose} but cannot be imported ({err}); "
               "run 'make demo' or 'pip install -e .' to install the workbench's dependencies")
        raise WorkbenchError(msg) from err
