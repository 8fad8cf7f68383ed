"""Declared parameter constraints: the check and its message come from one declaration.

Example::

    >>> check_param("eps_m", -1.0, Interval(float, 0, None, closed="neither"))
    Traceback (most recent call last):
    ...
    workbench.core.errors.ConfigError: 'eps_m' must be a float in (0, inf); got -1.0
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, is_dataclass
from typing import Literal

from workbench.core.errors import ConfigError

__all__ = ["Interval", "OneOf", "check_param", "validate_dataclass"]

_TYPE_NAMES = {int: "an int", float: "a float", str: "a string", bool: "a bool"}


@dataclass(frozen=True, slots=True)
class Interval:
    """A number of type ``kind`` in an interval; ``None`` bounds are open to infinity."""

    kind: type
    low: float | None
    high: float | None
    closed: Literal["both", "left", "right", "neither"] = "both"

    def describe(self) -> str:
        left = "[" if self.closed in ("both", "left") and self.low is not None else "("
        right = "]" if self.closed in ("both", "right") and self.high is not None else ")"
        low = "-inf" if self.low is None else _fmt(self.low)
        high = "inf" if self.high is None else _fmt(self.high)
        return f"{_TYPE_NAMES.get(self.kind, self.kind.__name__)} in {left}{low}, {high}{right}"

    def accepts(self, value: object) -> bool:
        if isinstance(value, bool) or not isinstance(value, int | float):
            return False
        if self.kind is int and not isinstance(value, int):
            return False
        if isinstance(value, float) and math.isnan(value):
            return False
        v = float(value)
        low_open = self.closed in ("right", "neither")
        high_open = self.closed in ("left", "neither")
        if self.low is not None and (v < self.low or (v == self.low and low_open)):
            return False
        return not (self.high is not None and (v > self.high or (v == self.high and high_open)))


@dataclass(frozen=True, slots=True)
class OneOf:
    """One of a fixed set of values."""

    options: tuple[object, ...]

    def describe(self) -> str:
        return "one of " + ", ".join(repr(o) for o in self.options)

    def accepts(self, value: object) -> bool:
        return value in self.options


def _fmt(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else str(x)


def check_param(name: str, value: object, constraint: Interval | OneOf) -> None:
    """Raise :class:`ConfigError` naming ``name``, the value and the allowed range."""
    if not constraint.accepts(value):
        msg = f"{name!r} must be {constraint.describe()}; got {value!r}"
        raise ConfigError(msg)


def validate_dataclass(
    obj: object, constraints: Mapping[str, Interval | OneOf], prefix: str = ""
) -> None:
    """Check every field of a dataclass instance that has a declared constraint."""
    if not is_dataclass(obj):
        raise TypeError(f"{obj!r} is not a dataclass instance")
    for f in fields(obj):
        if f.name in constraints:
            check_param(prefix + f.name, getattr(obj, f.name), constraints[f.name])


