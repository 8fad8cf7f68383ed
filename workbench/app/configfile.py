"""The one TOML config file as a whole: its tables, their defaults, a check and a JSON Schema.

Each layer reads its own table (``[ingest]``, ``[features]``, ``[model]`` ...; see
:data:`workbench.core.SECTIONS`) with :func:`workbench.core.load_config`. This module knows all of
them at once, for ``workbench config``: print a complete default file to start from
(:func:`default_toml`), check a file against every table before a long run (:func:`check_config`),
and describe the file as a JSON Schema (:func:`config_schema`; ``python -m workbench.app.configfile``
writes it to ``schemas/config/``, and a test fails when the committed file drifts).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

from workbench.analysis import DatasetConfig, FitConfig
from workbench.app.cluster import ClusterConfig
from workbench.app.config import IngestConfig
from workbench.app.perception import FramesConfig
from workbench.core import SECTIONS, ConfigError, config_to_dict, load_config
from workbench.features import PROFILES, FeatureConfig, PushConfig
from workbench.label import LabelsConfig
from workbench.replay import ReplayParams
from workbench.sim import SimConfig

__all__ = ["CONFIG_SCHEMA_VERSION", "SECTION_CLASSES", "check_config", "config_schema", "default_toml",
           "write_schema"]

CONFIG_SCHEMA_VERSION: Final = 1

SECTION_CLASSES: Final[dict[str, type]] = {
    "ingest": IngestConfig, "frames": FramesConfig, "features": FeatureConfig, "push": PushConfig,
    "dataset": DatasetConfig, "model": FitConfig, "labels": LabelsConfig, "sim": SimConfig,
    "replay": ReplayParams, "cluster": ClusterConfig,
}
"""Each table of the config file and the frozen dataclass it fills."""

_HINTS: Final[dict[str, str]] = {
    "ingest": "workbench ingest: topics, time sources, batch size, the viewing copy of each cloud",
    "frames": "how clouds reach the robot frame (tf, or this fixed camera extrinsic)",
    "features": "perception hyperparameters (workbench ingest, workbench features); --profile picks the base",
    "push": "the push detector on the wrench stream (push events, f_max)",
    "dataset": "the training table (workbench dataset, fit)",
    "model": "fitting and evaluation (workbench fit)",
    "labels": "words added to the label vocabulary",
    "sim": "simulated campaigns (workbench simulate, demo)",
    "replay": "twin parameters (workbench replay)",
    "cluster": "the Dask cluster of --cluster (ingest, features, push-events, simulate, replay)",
}
# [dataset] holds the push config too, but the file sets it in [push] (load_model_configs)
_SKIP: Final[dict[str, frozenset[str]]] = {"dataset": frozenset({"push"})}


def _defaults(profile: str | None) -> dict[str, object]:
    if profile is not None and profile not in PROFILES:
        raise ConfigError(f"unknown feature profile {profile!r}; choose one of {', '.join(PROFILES)}")
    out: dict[str, object] = {name: cls() for name, cls in SECTION_CLASSES.items()}
    out["features"] = PROFILES[profile or "paper"]
    return out


def check_config(path: Path) -> dict[str, object]:
    """Load every table of the config file at ``path``; the configs, or ConfigError on the first
    problem (unknown table or key, wrong type, value out of range), naming the file and the key."""
    if not Path(path).is_file():
        raise ConfigError(f"{path}: config file not found")
    return {name: load_config(cls, path, section=name) for name, cls in SECTION_CLASSES.items()}


# -- TOML ------------------------------------------------------------------------------------------

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _key(name: str) -> str:
    return name if _BARE_KEY.fullmatch(name) else json.dumps(name)


def _scalar(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # a JSON string is a TOML basic string
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_scalar(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{_key(str(k))} = {_scalar(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"cannot write {value!r} to TOML")


def _table(lines: list[str], name: str, data: Mapping[str, Any], skip: frozenset[str] = frozenset()) -> None:
    def records(v: object) -> bool:
        return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)

    items = [(k, v) for k, v in data.items() if k not in skip]
    scalars = [(k, v) for k, v in items if not isinstance(v, dict) and not records(v)]
    lines.append(f"[{name}]")
    for key, value in scalars:
        if value is None:
            lines.append(f"# {_key(key)} = (unset)")
        else:
            lines.append(f"{_key(key)} = {_scalar(value)}")
    for key, value in items:
        if isinstance(value, dict):
            lines.append("")
            _table(lines, f"{name}.{_key(key)}", value)
        elif records(value):
            for record in value:
                lines.append("")
                lines.append(f"[[{name}.{_key(key)}]]")
                lines.extend(f"{_key(k)} = {_scalar(v)}" for k, v in record.items())


def default_toml(profile: str | None = None, sections: tuple[str, ...] = ()) -> str:
    """A complete config file holding every default (``[features]`` from ``profile``), for a user to
    copy and edit; loading it gives back exactly the defaults. ``sections`` limits the tables."""
    unknown = [s for s in sections if s not in SECTION_CLASSES]
    if unknown:
        raise ConfigError(f"unknown section {unknown[0]!r} (sections: {', '.join(SECTIONS)})")
    defaults = _defaults(profile)
    lines = ["# workbench config: every key with its default value. Keep only what you change;",
             "# each command reads its own tables. Check a file with `workbench config check FILE`.", ""]
    for name in sections or tuple(SECTION_CLASSES):
        lines.append(f"# {_HINTS[name]}")
        _table(lines, name, config_to_dict(defaults[name]), _SKIP.get(name, frozenset()))
        lines.append("")
    return "\n".join(lines)


# -- JSON Schema -----------------------------------------------------------------------------------

def _type_schema(tp: Any) -> dict[str, Any]:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return _class_schema(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        inner = [_type_schema(a) for a in args]
        if len(inner) == 1:
            return inner[0]
        return {"anyOf": inner}
    if origin is typing.Literal:
        return {"enum": list(typing.get_args(tp))}
    if origin is tuple:
        items = typing.get_args(tp)
        if len(items) == 2 and items[1] is Ellipsis:
            return {"type": "array", "items": _type_schema(items[0])}
        return {"type": "array", "prefixItems": [_type_schema(a) for a in items], "minItems": len(items),
                "maxItems": len(items)}
    if origin is dict:
        _, vt = typing.get_args(tp)
        return {"type": "object", "additionalProperties": _type_schema(vt)}
    simple = {float: "number", int: "integer", bool: "boolean", str: "string"}
    if tp in simple:
        return {"type": simple[tp]}
    return {}


def _class_schema(cls: type, default: object | None = None) -> dict[str, Any]:
    """Schema of a config dataclass; ``default`` (an instance, else ``cls()`` when every field has a
    default) gives the default values."""
    hints = typing.get_type_hints(cls)
    if default is None:
        try:
            default = cls()
        except TypeError:  # a record type inside a list (e.g. one rock of the sim's table)
            default = None
    props: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        value = None if default is None else getattr(default, f.name)
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp) and isinstance(tp, type):
            props[f.name] = _class_schema(tp, value)
            continue
        prop = _type_schema(tp)
        if value is not None:
            prop["default"] = config_to_dict(value) if dataclasses.is_dataclass(value) else (
                _plain(value))
        props[f.name] = prop
    doc = (cls.__doc__ or "").strip().split("\n\n")[0]
    return {"type": "object", "description": " ".join(doc.split()), "properties": props,
            "additionalProperties": False}


def _plain(value: object) -> object:
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return config_to_dict(value)
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def config_schema() -> dict[str, Any]:
    """JSON Schema (draft 2020-12) of the config file: one object per table, no other keys."""
    props = {}
    defaults = _defaults(None)
    for name, cls in SECTION_CLASSES.items():
        sub = _class_schema(cls, defaults[name])
        for skipped in _SKIP.get(name, frozenset()):
            sub["properties"].pop(skipped, None)
        sub["description"] = _HINTS[name] + ". " + sub["description"]
        props[name] = sub
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": f"workbench/config.v{CONFIG_SCHEMA_VERSION}.json",
        "title": "workbench TOML config",
        "description": "One file for every command; each reads its own tables. Ranges are checked when "
                       "the file is loaded (workbench config check FILE).",
        "type": "object",
        "properties": props,
        "additionalProperties": False,
    }


def write_schema(out_dir: Path) -> Path:
    """Write the config's JSON Schema to ``out_dir/config.v<N>.json``; the path written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"config.v{CONFIG_SCHEMA_VERSION}.json"
    path.write_text(json.dumps(config_schema(), indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
    return path


if __name__ == "__main__":  # python -m workbench.app.configfile [OUT_DIR] (default schemas/config)
    import sys

    print(write_schema(Path(sys.argv[1] if len(sys.argv) > 1 else "schemas/config")))
