"""The model registry: models belong to the store they were fitted from.

Each model is two files under ``<root>/models/`` (paths in :mod:`workbench.store.layout`): the model
file ``<model_id>.pkl`` (written by the caller, who knows what a model is) and its row of the
``models`` table, ``<model_id>.parquet``, written after it, so a model is registered exactly when its
row exists. The row says what the model was made from (data hash, configs, features, metrics) and
when: ``created_ns`` (first fit of this id) and ``fitted_ns`` (last fit). The id is the caller's
deterministic hash of the training data and configs, so fitting the same data and configs again
keeps the one row: its ``created_ns`` stays, ``fitted_ns`` and the file are the new fit's, and the
model becomes the latest again. The latest model (largest ``fitted_ns``) is what commands use when
no model is named::

    entry = store.models.register(row, write_file=lambda path: save(model, path))
    store.models.latest()              # ModelEntry of the model fitted last, or None
    store.models.resolve("3f2a")       # by id or unique id prefix (MIN_PREFIX characters or more)
    store.query("SELECT model_id, n_runs, r2 FROM models ORDER BY fitted_ns DESC")
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final, Literal

from workbench.core.errors import StoreError, UsageError
from workbench.store import layout
from workbench.store.batch import to_table
from workbench.store.lock import FileLock
from workbench.store.rowfiles import RowFileTable
from workbench.store.runs import MIN_PREFIX

__all__ = ["MODELS_TABLE", "ModelEntry", "ModelNameError", "ModelRegistry"]

MODELS_TABLE: Final = "models"
_SHOWN = 5


class ModelNameError(StoreError, UsageError):
    """A model name (id or id prefix) matches no registered model or several (exit status 2)."""

    exit_code = 2


@dataclass(frozen=True)
class ModelEntry:
    """One registered model: its id, when it was first and last fitted, and its file (absolute)."""

    model_id: str
    created_ns: int
    fitted_ns: int
    path: Path

    @property
    def refitted(self) -> bool:
        """Whether the same data and configs had been fitted before (the id was registered already)."""
        return self.fitted_ns != self.created_ns


class ModelRegistry(RowFileTable):
    """The ``models`` table of the store at ``root`` and the model files beside its rows; its
    :meth:`table` lists the model fitted last first."""

    TABLE = MODELS_TABLE
    ORDER = "fitted_ns"
    WHAT = "model registry row"
    REDO = "fit the model again"

    def __init__(self, root: Path, *, readonly: bool = False) -> None:
        super().__init__(root, layout.models_dir(root), readonly=readonly)

    def file(self, model_id: str) -> Path:
        """Where the model file of ``model_id`` lives (``models/<model_id>.pkl``)."""
        return layout.model_file(self.root, model_id)

    def entries(self) -> list[ModelEntry]:
        """Every registered model, the one fitted last first."""
        rows = self.table().select(["model_id", "created_ns", "fitted_ns", "file"]).to_pylist()
        return [ModelEntry(str(r["model_id"]), int(r["created_ns"]), int(r["fitted_ns"]),
                           self.root / str(r["file"])) for r in rows]

    def latest(self) -> ModelEntry | None:
        """The model fitted last (None when the store has none)."""
        entries = self.entries()
        return entries[0] if entries else None

    def resolve(self, name: str) -> ModelEntry:
        """The registered model ``name`` means: its id or a unique prefix of it (at least
        :data:`~workbench.store.runs.MIN_PREFIX` characters). A :class:`ModelNameError` when none or
        several match."""
        name = name.strip()
        entries = self.entries()
        exact = [e for e in entries if e.model_id == name]
        found = exact or ([e for e in entries if e.model_id.startswith(name)] if len(name) >= MIN_PREFIX
                          else [])
        if len(found) == 1:
            return found[0]
        if not found:
            short = ("" if len(name) >= MIN_PREFIX
                     else f" (an id prefix needs at least {MIN_PREFIX} characters)")
            raise ModelNameError(f"no model file or registered model {name!r} in the store at {self.root}"
                                 f"{short}; list the models with 'workbench models' or pass --model FILE")
        listed = ", ".join(e.model_id for e in found[:_SHOWN])
        more = f" and {len(found) - _SHOWN} more" if len(found) > _SHOWN else ""
        raise ModelNameError(f"{name!r} matches {len(found)} models: {listed}{more}; give more of the id")

    def register(self, row: Mapping[str, object], write_file: Callable[[Path], object], *,
                 now_ns: int | None = None) -> ModelEntry:
        """Write the model file (``write_file(path)``, which must write ``path`` atomically) and then its
        row, under the model's lock. ``row`` holds every column of the ``models`` table except
        ``created_ns``, ``fitted_ns`` and ``file``, which are filled in: a model id registered before
        keeps its ``created_ns``."""
        self.writable_folder()
        model_id = str(row["model_id"])
        path = self.file(model_id)
        row_file = layout.model_row_file(self.root, model_id)
        fitted = time.time_ns() if now_ns is None else now_ns
        with FileLock(layout.lock_path(self.root, f"model-{model_id}")):
            created = fitted
            if row_file.is_file():
                try:
                    earlier = self.read_row(row_file).column("created_ns").to_pylist()
                    created = int(earlier[0]) if earlier else fitted
                except StoreError:
                    created = fitted  # an unreadable row is replaced by this one
            write_file(path)
            full = {**row, "created_ns": created, "fitted_ns": fitted,
                    "file": str(path.relative_to(self.root))}
            self.write_row(row_file, to_table(self.schema, {k: [v] for k, v in full.items()}))
        return ModelEntry(model_id, created, fitted, path)

    def check(self) -> Sequence[tuple[Path, Literal["missing", "unreadable"], str]]:
        """What is wrong with the registry, as (path, kind, detail): a row file that cannot be read
        (``unreadable``) or whose model file is gone (``missing``)."""
        problems: list[tuple[Path, Literal["missing", "unreadable"], str]] = []
        for row_file in self.row_files():
            try:
                rows = self.read_row(row_file).column("file").to_pylist()
            except StoreError as err:
                problems.append((row_file, "unreadable", f"not a readable models row ({err})"))
                continue
            problems.extend((self.root / str(rel), "missing",
                             f"the model file of registry row {row_file.name} is missing")
                            for rel in rows if not (self.root / str(rel)).is_file())
        return problems
