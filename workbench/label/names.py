"""Labels parsed out of bag names: ``{terrain}_{rock}_run{n}`` finds ``uphill``, ``rock2`` in
``sim_uphill_rock2_run007.mcap``.

A pattern is literal text with placeholders ``{name}`` or ``{name:regex}``. The label fields
``terrain``, ``rock`` and ``outcome`` are taken from the name; any other placeholder (``{n}``,
``{date}``) only has to match. ``{n}`` matches digits, other placeholders a run of characters
without ``_``, ``/`` or ``.`` unless a regex is given. The pattern may match anywhere in the name
without its bag suffix, but only at the start of a word (after ``_``, ``-``, ``.`` or a space).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Final

from workbench.label.vocabulary import LabelInputError

__all__ = ["NAME_FIELDS", "NamePattern"]

NAME_FIELDS: Final = ("terrain", "rock", "outcome")
_PLACEHOLDER = re.compile(r"\{([A-Za-z_][A-Za-z0-9_]*)(?::((?:[^{}]|\{[0-9,]*\})+))?\}")
_DEFAULT = r"[^_/.\s]+"


@dataclass(frozen=True)
class NamePattern:
    """A compiled name pattern (see the module docstring); :meth:`parse` applies it to one name."""

    pattern: str
    regex: re.Pattern[str]
    fields: tuple[str, ...]

    @classmethod
    def compile(cls, pattern: str) -> NamePattern:
        """Compile ``pattern``; LabelInputError when it is malformed or captures no label field."""
        parts: list[str] = [r"(?<![^_\-.\s])"]
        fields: list[str] = []
        seen: set[str] = set()
        pos = 0
        for m in _PLACEHOLDER.finditer(pattern):
            literal = pattern[pos:m.start()]
            if "{" in literal or "}" in literal:
                raise LabelInputError(f"name pattern {pattern!r}: unbalanced brace in {literal!r}")
            parts.append(re.escape(literal))
            name, custom = m.group(1), m.group(2)
            if name in seen:
                raise LabelInputError(f"name pattern {pattern!r} uses {{{name}}} twice")
            seen.add(name)
            sub = custom if custom is not None else (r"\d+" if name == "n" else _DEFAULT)
            try:
                re.compile(sub)
            except re.error as err:
                raise LabelInputError(f"name pattern {pattern!r}: {{{name}:{sub}}} is not a regular "
                                      f"expression ({err})") from err
            if name in NAME_FIELDS:
                parts.append(f"(?P<{name}>{sub})")
                fields.append(name)
            else:
                parts.append(f"(?:{sub})")
            pos = m.end()
        tail = pattern[pos:]
        if "{" in tail or "}" in tail:
            raise LabelInputError(f"name pattern {pattern!r}: unbalanced brace in {tail!r}")
        parts.append(re.escape(tail))
        if not fields:
            raise LabelInputError(f"name pattern {pattern!r} captures no label field; use "
                                  f"{', '.join('{' + f + '}' for f in NAME_FIELDS)}")
        return cls(pattern, re.compile("".join(parts)), tuple(fields))

    def example(self) -> str | None:
        """A name the pattern matches (``flat_rock1_run1`` for ``{terrain}_{rock}_run{n}``), to show a
        user what it expects; ``None`` when a placeholder's own regex rejects the stock values."""
        stock = {"terrain": "flat", "rock": "rock1", "outcome": "moved", "n": "1"}
        name = _PLACEHOLDER.sub(lambda m: stock.get(m.group(1), "x"), self.pattern)
        return name if self.parse(name) is not None else None

    def parse(self, name: str) -> dict[str, str] | None:
        """The label fields found in ``name`` (terrain and outcome lower-cased), or None if no match."""
        m = self.regex.search(name)
        if m is None:
            return None
        found = {f: m.group(f) for f in self.fields}
        return {f: v.lower() if f in ("terrain", "outcome") else v for f, v in found.items()}
