"""Frozen-dataclass configs loaded from TOML, with CLI overrides.

A config class is a frozen dataclass whose fields have defaults (the study's values live in those
defaults, in one place). Nested dataclasses map to TOML tables. Unknown keys and wrong types are
errors that name the file, the key and what was expected; value ranges are checked by the class
itself (``__post_init__`` with :func:`workbench.core.params.validate_dataclass`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from workbench.core.errors import ConfigError

__all__ = ["SECTIONS", "config_from_mapping", "config_hash", "config_to_dict", "load_config",
           "read_config_file"]

T = TypeVar("T")

#: The top-level tables of the one TOML config file, each read by the layer that owns it. A table
#: not in this list is an error (a misspelt ``[featurs]`` would otherwise leave every default in use).
SECTIONS: tuple[str, ...] = ("ingest", "frames", "features", "push", "dataset", "model", "labels", "sim",
                             "replay", "cluster")


def read_config_file(path: Path) -> dict[str, Any]:
    """The sections of a TOML config file; :class:`ConfigError` (one line naming the file) when it is
    missing, unreadable, not TOML, or has a section no use case reads."""
    import tomllib  # 5 ms on import: only when a file is read

    try:
        with Path(path).open("rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError as err:
        raise ConfigError(f"{path}: config file not found") from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML ({err})") from err
    except OSError as err:
        raise ConfigError(f"{path}: cannot read config ({err.strerror})") from err
    unknown = sorted(set(data) - set(SECTIONS))
    if unknown:
        raise ConfigError(f"{path}: unknown section [{unknown[0]}] (sections: {', '.join(SECTIONS)})")
    return data


def load_config(cls: type[T], path: Path | None = None, overrides: Mapping[str, Any] | None = None,
                section: str | None = None, *, base: T | None = None) -> T:
    """Build ``cls`` from the TOML file at ``path`` (optional), then apply ``overrides``.

    ``section`` picks a top-level table of the file (e.g. ``"features"``); missing sections give the
    defaults, or the values of ``base`` (a named profile) when given, which the file's keys override
    one by one. Tables of the file not in :data:`SECTIONS` are errors. Override keys may be dotted
    (``"ground.cos_threshold"``).
    """
    data: dict[str, Any] = {}
    where = "defaults"
    if path is not None:
        where = str(path)
        data = read_config_file(path)
        if section is not None:
            sub = data.get(section, {})
            if not isinstance(sub, dict):
                raise ConfigError(f"{path}: [{section}] must be a table")
            data = sub
    if base is not None:
        data = _merge(config_to_dict(base), data)
    for key, value in (overrides or {}).items():
        if value is None:
            continue
        node = data
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return config_from_mapping(cls, data, where=where, prefix=f"{section}." if section else "")


def _merge(under: dict[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(under)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def config_from_mapping(cls: type[T], data: Mapping[str, Any], where: str = "config",
                        prefix: str = "") -> T:
    """Recursively build a frozen dataclass from plain data, checking keys and types."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - names)
    if unknown:
        allowed = ", ".join(sorted(names))
        raise ConfigError(f"{where}: unknown key {prefix + unknown[0]!r} (allowed: {allowed})")
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        kwargs[name] = _coerce(hints[name], value, where, prefix + name)
    try:
        return cls(**kwargs)
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}") from None


def _coerce(tp: Any, value: Any, where: str, key: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: {key!r} must be a table")
        return config_from_mapping(tp, value, where, key + ".")
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(arg, value, where, key)
            except ConfigError as err:
                errors.append(str(err))
        raise ConfigError(errors[0] if errors else f"{where}: bad value for {key!r}")
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where}: {key!r} must be a table; got {value!r}")
        kt, vt = typing.get_args(tp)
        return {_coerce(kt, k, where, key): _coerce(vt, v, where, f"{key}.{k}") for k, v in value.items()}
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: {key!r} must be a list; got {value!r}")
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, where, key) for v in value)
        if len(args) != len(value):
            raise ConfigError(f"{where}: {key!r} must have {len(args)} items; got {len(value)}")
        return tuple(_coerce(a, v, where, key) for a, v in zip(args, value, strict=True))
    if origin is typing.Literal:
        options = typing.get_args(tp)
        if value not in options:
            raise ConfigError(f"{where}: {key!r} must be one of {', '.join(map(repr, options))}; "
                              f"got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: {key!r} must be a number; got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: {key!r} must be an integer; got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: {key!r} must be true or false; got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: {key!r} must be a string; got {value!r}")
        return value
    return value


def config_to_dict(cfg: object) -> dict[str, Any]:
    """Plain-data form of a config (tuples become lists), for provenance records."""
    if not dataclasses.is_dataclass(cfg) or isinstance(cfg, type):
        raise TypeError(f"{cfg!r} is not a dataclass instance")
    out = dataclasses.asdict(cfg)
    return json.loads(json.dumps(out, default=list))  # type: ignore[no-any-return]


def config_hash(cfg: object) -> str:
    """Stable short hash of a config's values (16 hex digits)."""
    text = json.dumps(config_to_dict(cfg), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]
