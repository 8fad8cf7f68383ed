"""Optional-dependency gate: import heavy or optional packages with a clear error when missing."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping
from types import ModuleType
from typing import Any, Generic, TypeVar

from workbench.core.errors import WorkbenchError

__all__ = ["DeferredMapping", "deferred", "require"]

K = TypeVar("K")
V = TypeVar("V")


def require(module: str, purpose: str) -> ModuleType:
    """Import ``module`` or raise a :class:`WorkbenchError` that says what needs it and how to fix it."""
    try:
        return importlib.import_module(module)
    except ImportError as err:
        msg = (f"{module} is needed for {purpose} but cannot be imported ({err}); "
               "run 'make demo' or 'pip install -e .' to install the workbench's dependencies")
        raise WorkbenchError(msg) from err


def deferred(module: str, name: str) -> Callable[..., Any]:
    """A stand-in for the callable ``module.name`` (a function or a class) that imports ``module`` when
    first called, for a module that only some runs of a command need (``ingest`` computes features
    only without ``--no-features``). Callers type it with the real name under ``TYPE_CHECKING``."""
    target: list[Callable[..., Any]] = []

    def call(*args: Any, **kwargs: Any) -> Any:
        if not target:
            target.append(getattr(importlib.import_module(module), name))
        return target[0](*args, **kwargs)

    call.__name__ = call.__qualname__ = name
    call.__doc__ = f"{module}.{name}, imported when first called."
    return call


class DeferredMapping(Mapping[K, V], Generic[K, V]):
    """A read-only mapping whose values are ``module.name`` objects (``"module:name"`` strings),
    each imported on its first lookup: a mapping of implementations (bag readers by format) whose
    modules a run that uses one of them need not all load. Callers type it with the values'
    real type (``READERS: Mapping[BagFormat, type[BagReader]] = DeferredMapping({...})``)."""

    def __init__(self, homes: Mapping[K, str]) -> None:
        self._homes = dict(homes)

    def __getitem__(self, key: K) -> V:
        module, _, name = self._homes[key].partition(":")
        value: V = getattr(importlib.import_module(module), name)
        return value

    def __contains__(self, key: object) -> bool:  # without importing (Mapping's looks the value up)
        return key in self._homes

    def __iter__(self) -> Iterator[K]:
        return iter(self._homes)

    def __len__(self) -> int:
        return len(self._homes)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._homes!r})"
