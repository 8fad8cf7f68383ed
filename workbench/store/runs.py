"""Naming runs: the one resolver every command that takes runs goes through.

A run is named by its id, a unique prefix of the id (:data:`MIN_PREFIX` characters or more), its
bag name (the file or folder name of its ``source_path``, with or without the bag suffix), or a
path to its bag (absolute or relative to the working directory; resolved)::

    store.resolve_runs(["sim_uphill_rock3_run003", "c7f8f9a2", "bags/sim_flat_rock1_run001.mcap"])

The rules, in order: an exact run id wins; a name with a path separator (or ``~``, ``.``, ``..``)
is a path and matches the runs ingested from that file or folder; otherwise the bag names are
tried, then the id prefixes. A name that matches several runs is an :class:`AmbiguousRunError`
listing them (short id and bag name each, with its folder when bag names repeat); one that matches
none is a :class:`RunNotFoundError`. Both are :class:`~workbench.core.errors.StoreError` and
:class:`~workbench.core.errors.UsageError` (exit status 2), with a one-line message naming the name
and the reason.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from workbench.core.errors import StoreError, UsageError

__all__ = [
    "BAG_SUFFIXES",
    "MIN_PREFIX",
    "SHORT_ID_LENGTH",
    "AmbiguousRunError",
    "RunName",
    "RunNameError",
    "RunNotFoundError",
    "bag_name",
    "bag_stem",
    "resolve_run",
    "resolve_runs",
    "short_id",
]

BAG_SUFFIXES: Final = (".bag", ".mcap", ".db3", ".zstd")
"""Suffixes dropped from a bag name to get the stem a run is also known by (``x.mcap.zstd``: ``x``)."""
MIN_PREFIX: Final = 4
"""Shortest run id prefix that names a run (shorter ones match too much by accident)."""
SHORT_ID_LENGTH: Final = 12
"""Length of the short run id that listings show (unique in any store of a sane size)."""

_SEPARATORS = re.compile(r"[/\\]")
_SHOWN = 5


def bag_name(source_path: str) -> str:
    """The file or folder name of a run's ``source_path`` (either separator; trailing ones ignored)."""
    return _SEPARATORS.split(source_path.rstrip("/\\"))[-1]


def _stems(name: str) -> list[str]:
    """``name`` without each bag suffix in turn: ``a.mcap.zstd`` -> ``a.mcap``, ``a``."""
    out: list[str] = []
    while (suffix := next((s for s in BAG_SUFFIXES if name.lower().endswith(s)), None)) is not None:
        name = name[: -len(suffix)]
        if not name:
            break
        out.append(name)
    return out


def bag_stem(source_path: str) -> str:
    """The bag name without its bag suffixes (:data:`BAG_SUFFIXES`): ``flat_rock1_run001``."""
    name = bag_name(source_path)
    stems = _stems(name)
    return stems[-1] if stems else name


def short_id(run_id: str) -> str:
    """The first :data:`SHORT_ID_LENGTH` characters of a run id, as listings show it."""
    return run_id[:SHORT_ID_LENGTH]


@dataclass(frozen=True, slots=True)
class RunName:
    """What a run can be called by: its id and the path of its bag (``runs.source_path``)."""

    run_id: str
    source_path: str

    @property
    def name(self) -> str:
        """The bag name: the file or folder name of ``source_path``."""
        return bag_name(self.source_path)

    @property
    def names(self) -> tuple[str, ...]:
        """Every bag name the run answers to: the name, then without each suffix in turn."""
        return (self.name, *_stems(self.name))

    def describe(self, *, folder: bool = False) -> str:
        """``<short id> (<bag name>)``, as the errors list candidates; with ``folder`` the bag name
        is preceded by its folder's name (``day2/flat_rock1_run001.bag``)."""
        shown = self.name
        if folder:
            parent = bag_name(self.source_path.rstrip("/\\")[: -len(self.name)]) if self.name else ""
            shown = f"{parent}/{shown}" if parent else shown
        return f"{short_id(self.run_id)} ({shown})"


class RunNameError(StoreError, UsageError):
    """A run name the user gave names no run or several runs (a usage error, exit status 2)."""

    exit_code = 2

    def __init__(self, message: str, name: str) -> None:
        super().__init__(message)
        self.name = name


class RunNotFoundError(RunNameError):
    """No run of the store matches the name (by id, id prefix, bag name or path)."""


class AmbiguousRunError(RunNameError):
    """Several runs match the name; ``candidates`` are their ids, sorted."""

    def __init__(self, message: str, name: str, candidates: Sequence[str]) -> None:
        super().__init__(message, name)
        self.candidates = tuple(candidates)


def _shown(name: str) -> str:
    return repr(name if len(name) <= 80 else name[:77] + "...")


def _is_path(name: str) -> bool:
    seps = {"/", os.sep, *([os.altsep] if os.altsep else [])}
    return any(s in name for s in seps) or name.startswith("~") or name in (".", "..")


def _same_file(wanted: Path, source_path: str) -> bool:
    source = Path(source_path)
    if Path(os.path.normpath(source)) == wanted:
        return True
    try:
        return source.resolve() == wanted
    except (OSError, RuntimeError):  # a symlink loop: it cannot be the file given
        return False


def _matches(name: str, runs: Sequence[RunName]) -> list[RunName]:
    if _is_path(name):
        try:
            wanted = Path(name).expanduser().resolve()
        except (OSError, RuntimeError):
            return []
        return [r for r in runs if _same_file(wanted, r.source_path)]
    by_name = [r for r in runs if name in r.names]
    if by_name or len(name) < MIN_PREFIX:
        return by_name
    return [r for r in runs if r.run_id.startswith(name)]


def resolve_run(name: str, runs: Sequence[RunName], *, where: str = "the store") -> str:
    """The id of the one run among ``runs`` that ``name`` means (rules in the module docstring).

    ``where`` says which store, for the not-found message (``"the store at /data/store"``). Raises
    :class:`RunNotFoundError` or :class:`AmbiguousRunError`."""
    name = name.strip() if isinstance(name, str) else str(name)
    if any(r.run_id == name for r in runs):
        return name
    found = _matches(name, runs) if name else []
    if len(found) == 1:
        return found[0].run_id
    if not found:
        short = "" if _is_path(name) or len(name) >= MIN_PREFIX else (
            f", and an id prefix needs at least {MIN_PREFIX} characters")
        raise RunNotFoundError(f"no run {_shown(name)} in {where} (no id, id prefix, bag name or path of a "
                               f"run matches it{short}); list the runs with 'workbench runs'", name)
    ranked = sorted(found, key=lambda r: r.run_id)
    same_name = len({r.name for r in ranked}) < len(ranked)  # then the folders tell them apart
    listed = ", ".join(r.describe(folder=same_name) for r in ranked[:_SHOWN])
    more = f" and {len(ranked) - _SHOWN} more" if len(ranked) > _SHOWN else ""
    raise AmbiguousRunError(f"{_shown(name)} matches {len(ranked)} runs: {listed}{more}; give more of the "
                            "run id or the bag's path", name, [r.run_id for r in ranked])


def resolve_runs(names: Iterable[str], runs: Sequence[RunName], *, where: str = "the store") -> list[str]:
    """The ids of the runs ``names`` mean, in the order given, each once (see :func:`resolve_run`);
    the first name that names no run or several raises."""
    out: list[str] = []
    for name in names:
        run_id = resolve_run(name, runs, where=where)
        if run_id not in out:
            out.append(run_id)
    return out
