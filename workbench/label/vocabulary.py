"""The label vocabulary: which values each label field admits, versioned, extensible by a project.

The built-in vocabulary (version :data:`VOCABULARY_VERSION`) is the study's: terrain ``flat``,
``uphill``, ``downhill``; outcome ``moved``, ``not_moved``, ``unclear``; rock ids free-form (a
pattern); ``valid`` true or false; a push window; a note. A project extends it in the ``[labels]``
section of its config (values are only ever added, so labels stay readable by every project)::

    [labels]
    extra_terrain = ["gravel", "sand"]
    extra_outcome = ["tipped"]
    rocks = ["rock0", "rock1", "rock2"]     # a closed list of rock ids (default: any id)
    rock_pattern = "rock[0-9]+"            # or a pattern rock ids must match

The JSON schema ``schemas/labels/vocabulary.v1.json`` is generated from this module
(``python -m workbench.label``); a test fails when the two drift apart.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from workbench.core import ConfigError, LabelError, UsageError, load_config
from workbench.store import LABEL_FIELDS, LabelField, LabelValue, labels_document

__all__ = [
    "DEFAULT_ROCK_PATTERN",
    "LABEL_FIELDS",
    "REQUIRED_FIELDS",
    "VOCABULARY_VERSION",
    "LabelInputError",
    "LabelsConfig",
    "Vocabulary",
    "load_vocabulary",
    "vocabulary_document",
    "write_label_schema_files",
]

VOCABULARY_VERSION: Final = 1
BASE_TERRAIN: Final = ("flat", "uphill", "downhill")
BASE_OUTCOME: Final = ("moved", "not_moved", "unclear")
DEFAULT_ROCK_PATTERN: Final = r"[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}"
REQUIRED_FIELDS: Final[tuple[LabelField, ...]] = ("terrain", "rock", "outcome")
"""A run counts as labelled when all of these are set (``valid`` defaults to true)."""
NOTE_MAX_CHARS: Final = 2000

_WORD = re.compile(r"[a-z][a-z0-9_]{0,31}")
_TRUE = frozenset({"true", "yes", "y", "1", "valid"})
_FALSE = frozenset({"false", "no", "n", "0", "invalid"})


class LabelInputError(LabelError, UsageError):
    """A label value, run name or label file the user gave cannot be used (exit status 2)."""


@dataclass(frozen=True)
class LabelsConfig:
    """The ``[labels]`` section of a project config: values added to the built-in vocabulary."""

    extra_terrain: tuple[str, ...] = ()
    extra_outcome: tuple[str, ...] = ()
    rocks: tuple[str, ...] = ()
    rock_pattern: str = DEFAULT_ROCK_PATTERN

    def __post_init__(self) -> None:
        for key, values, base in (("extra_terrain", self.extra_terrain, BASE_TERRAIN),
                                  ("extra_outcome", self.extra_outcome, BASE_OUTCOME)):
            for value in values:
                if not _WORD.fullmatch(value):
                    raise ConfigError(f"[labels] {key}: {value!r} is not a label word (lower-case letters, "
                                      "digits and '_', starting with a letter, at most 32)")
            if len(set(values) | set(base)) != len(values) + len(base):
                raise ConfigError(f"[labels] {key} repeats a value or one of the built-in ones "
                                  f"({', '.join(base)})")
        try:
            pattern = re.compile(self.rock_pattern)
        except re.error as err:
            raise ConfigError(f"[labels] rock_pattern {self.rock_pattern!r} is not a regular expression "
                              f"({err})") from err
        for rock in self.rocks:
            if not pattern.fullmatch(rock):
                raise ConfigError(f"[labels] rocks: {rock!r} does not match rock_pattern "
                                  f"{self.rock_pattern!r}")


@dataclass(frozen=True)
class Vocabulary:
    """Allowed values of each label field; :meth:`check` and :meth:`parse` validate user input."""

    terrain: tuple[str, ...] = BASE_TERRAIN
    outcome: tuple[str, ...] = BASE_OUTCOME
    rocks: tuple[str, ...] = ()
    rock_pattern: str = DEFAULT_ROCK_PATTERN
    version: int = VOCABULARY_VERSION

    @classmethod
    def from_config(cls, config: LabelsConfig) -> Vocabulary:
        """The built-in vocabulary extended by a project's ``[labels]`` section."""
        return cls(terrain=BASE_TERRAIN + config.extra_terrain, outcome=BASE_OUTCOME + config.extra_outcome,
                   rocks=config.rocks, rock_pattern=config.rock_pattern)

    def allowed(self, name: LabelField) -> str:
        """The allowed values of a field, as a phrase for messages."""
        if name == "terrain":
            return ", ".join(self.terrain)
        if name == "outcome":
            return ", ".join(self.outcome)
        if name == "rock":
            return ", ".join(self.rocks) if self.rocks else f"ids matching {self.rock_pattern}"
        if name == "valid":
            return "true or false"
        if name == "window":
            return "two times START < END"
        return f"text of at most {NOTE_MAX_CHARS} characters"

    def _bad(self, name: str, value: object) -> LabelInputError:
        if name not in LABEL_FIELDS:
            return LabelInputError(f"unknown label field {name!r} (fields: {', '.join(LABEL_FIELDS)})")
        return LabelInputError(f"bad {name} {value!r}: allowed {self.allowed(name)}")

    def check(self, name: str, value: object) -> LabelValue:
        """Return ``value`` if field ``name`` admits it (None always: it unsets), else raise.

        Typed values: text for terrain, rock, outcome and note; bool for valid; (start_ns, end_ns)
        integers for window. Raises :class:`LabelInputError` naming the allowed values.
        """
        if name not in LABEL_FIELDS:
            raise self._bad(name, value)
        if value is None:
            return None
        ok = False
        if name == "terrain":
            ok = value in self.terrain
        elif name == "outcome":
            ok = value in self.outcome
        elif name == "rock":
            ok = isinstance(value, str) and (value in self.rocks if self.rocks
                                             else re.fullmatch(self.rock_pattern, value) is not None)
        elif name == "valid":
            ok = isinstance(value, bool)
        elif name == "window":
            ok = (isinstance(value, tuple) and len(value) == 2
                  and all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in value)
                  and value[0] < value[1])
        else:
            ok = isinstance(value, str) and len(value) <= NOTE_MAX_CHARS
        if not ok:
            raise self._bad(name, value)
        return value  # type: ignore[return-value]

    def parse(self, name: str, text: str) -> LabelValue:
        """A field's value from text (a CSV cell, a command-line flag); '' unsets (None).

        valid: true/false, yes/no, 1/0, valid/invalid; window: ``START_NS END_NS`` (integers).
        """
        text = text.strip()
        if name not in LABEL_FIELDS:
            raise self._bad(name, text)
        if text == "":
            return None
        if name == "valid":
            low = text.lower()
            if low in _TRUE:
                return True
            if low in _FALSE:
                return False
            raise self._bad(name, text)
        if name == "window":
            parts = text.replace(",", " ").split()
            try:
                start, end = (int(p) for p in parts)
            except ValueError:
                raise self._bad(name, text) from None
            return self.check(name, (start, end))
        return self.check(name, text)

    def document(self) -> dict[str, object]:
        """This vocabulary as a JSON schema of one label record (see :func:`vocabulary_document`)."""
        rock: dict[str, object] = {"type": "string", "description": "rock id"}
        if self.rocks:
            rock["enum"] = list(self.rocks)
        else:
            rock["pattern"] = f"^(?:{self.rock_pattern})$"
        ns = {"type": "integer", "minimum": 0, "description": "since the Unix epoch (ns)"}
        return {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "$id": f"https://workbench.invalid/schemas/labels/vocabulary.v{self.version}.json",
            "title": "workbench label vocabulary",
            "description": ("Values a run label may take. A project adds values in the [labels] section of "
                            "its config (extra_terrain, extra_outcome, rocks, rock_pattern); null unsets a "
                            "field."),
            "version": self.version,
            "type": "object",
            "properties": {
                "terrain": {"enum": [*self.terrain, None], "description": "terrain the rock sat on"},
                "rock": {"anyOf": [rock, {"type": "null"}]},
                "outcome": {"enum": [*self.outcome, None], "description": "whether the push moved the rock"},
                "valid": {"type": ["boolean", "null"], "default": True,
                          "description": "false excludes the run from fitting"},
                "window": {"anyOf": [{"type": "array", "prefixItems": [ns, ns], "minItems": 2, "maxItems": 2,
                                      "description": "hand-set push window [start_ns, end_ns], start < end"},
                                     {"type": "null"}]},
                "note": {"type": ["string", "null"], "maxLength": NOTE_MAX_CHARS, "description": "free text"},
            },
            "additionalProperties": False,
            "x-required-for-labelled": list(REQUIRED_FIELDS),
            "x-config": {"section": "labels", "keys": {
                "extra_terrain": "terrain values added to the built-in ones",
                "extra_outcome": "outcome values added to the built-in ones",
                "rocks": "closed list of rock ids (empty: any id matching rock_pattern)",
                "rock_pattern": "regular expression every rock id must match in full",
            }},
        }

    def as_json(self) -> dict[str, object]:
        """Plain data for the web page: the values of each field and what a run needs to be labelled."""
        return {"version": self.version, "terrain": list(self.terrain), "outcome": list(self.outcome),
                "rocks": list(self.rocks), "rock_pattern": self.rock_pattern, "fields": list(LABEL_FIELDS),
                "required": list(REQUIRED_FIELDS), "note_max_chars": NOTE_MAX_CHARS}


def load_vocabulary(path: Path | None = None, overrides: Mapping[str, object] | None = None) -> Vocabulary:
    """The vocabulary of a project: built-in values plus the ``[labels]`` section of ``path`` (TOML)."""
    return Vocabulary.from_config(load_config(LabelsConfig, path, dict(overrides or {}), section="labels"))


def vocabulary_document() -> dict[str, object]:
    """The built-in vocabulary as a JSON schema (what ``vocabulary.v<N>.json`` holds)."""
    return Vocabulary().document()


def write_label_schema_files(out_dir: Path) -> list[Path]:
    """Write ``vocabulary.v<N>.json`` and ``labels.v<N>.json`` (the label database) into ``out_dir``."""
    from workbench.store import LABELS_SCHEMA_VERSION

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    docs = ((f"vocabulary.v{VOCABULARY_VERSION}.json", vocabulary_document()),
            (f"labels.v{LABELS_SCHEMA_VERSION}.json", labels_document()))
    written = []
    for name, doc in docs:
        path = out_dir / name
        path.write_text(json.dumps(doc, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")
        written.append(path)
    return written
