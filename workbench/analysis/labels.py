"""Run labels for the dataset: from the labelling tables when present, else inferred at ingest.

Per run and field the first source that knows wins: the ``labels`` view (a person's labels, see
the label layer), then the simulator's ``<bag>.truth.json`` sidecar beside the source, then the
source's file name (the study's ``..._<terrain>_<rock>_...`` pattern, e.g.
``2024_03_01_uphill_rock3_take2.bag`` or the simulator's ``sim_flat_rock0_run007``). A run nobody
marked invalid is valid.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Literal

import pyarrow as pa

__all__ = ["LABEL_COLUMNS", "TERRAINS", "LabelSource", "RunLabel", "labels_from_name", "labels_from_truth",
           "labels_table", "resolve_labels", "truth_sidecar"]

TERRAINS: Final = ("uphill", "flat", "downhill")
LabelSource = Literal["labels", "truth", "name", "none"]

LABEL_COLUMNS: Final = ("run_id", "terrain", "rock", "outcome", "valid", "window_start_ns", "window_end_ns",
                        "label_source", "outcome_source")

_TOKEN = re.compile(r"[A-Za-z0-9]+")
_ROCK = re.compile(r"rock\d+", re.IGNORECASE)
_SUFFIXES = (".bag", ".mcap", ".db3", ".active")


@dataclass(frozen=True)
class RunLabel:
    """What is known about one run. ``outcome``: 'moved', 'not_moved' or None; ``label_source``:
    the highest-ranked source that gave any field; ``outcome_source``: the one that gave the
    outcome (None without an outcome)."""

    run_id: str
    terrain: str | None = None
    rock: str | None = None
    outcome: str | None = None
    valid: bool = True
    window_start_ns: int | None = None
    window_end_ns: int | None = None
    label_source: LabelSource = "none"
    outcome_source: LabelSource | None = None


def labels_from_name(source_path: str) -> dict[str, str]:
    """Terrain and rock from a bag's name (``{}`` when the name does not follow the pattern)."""
    name = Path(source_path.rstrip("/")).name
    tokens = [t.lower() for t in _TOKEN.findall(name)]
    out: dict[str, str] = {}
    for i, tok in enumerate(tokens):
        if tok in TERRAINS and "terrain" not in out:
            out["terrain"] = tok
            if i + 1 < len(tokens) and _ROCK.fullmatch(tokens[i + 1]):
                out["rock"] = tokens[i + 1]
    if "rock" not in out:
        rocks = [t for t in tokens if _ROCK.fullmatch(t)]
        if len(rocks) == 1:
            out["rock"] = rocks[0]
    return out


def truth_sidecar(source_path: str) -> Path | None:
    """The ``<bag name>.truth.json`` beside a source (None when there is none)."""
    src = Path(source_path.rstrip("/"))
    names = [src.name]
    stem = src.name
    for suffix in _SUFFIXES:
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
            names.append(stem)
    for name in names:
        candidate = src.parent / f"{name}.truth.json"
        if candidate.is_file():
            return candidate
    return None


def labels_from_truth(source_path: str) -> dict[str, Any]:
    """Terrain, rock and outcome from the simulator's truth sidecar (``{}`` without one or when it
    cannot be read: the name is tried next)."""
    path = truth_sidecar(source_path)
    if path is None:
        return {}
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    if not isinstance(doc, dict):
        return {}
    out: dict[str, Any] = {}
    if isinstance(doc.get("terrain"), str):
        out["terrain"] = doc["terrain"]
    if isinstance(doc.get("rock"), str):
        out["rock"] = doc["rock"]
    if isinstance(doc.get("moved"), bool):
        out["outcome"] = "moved" if doc["moved"] else "not_moved"
    return out


def _from_row(row: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key in ("terrain", "rock", "outcome", "valid", "window_start_ns", "window_end_ns"):
        value = row.get(key)
        if value is not None:
            out[key] = value
    return out


def resolve_labels(runs: Iterable[tuple[str, str]], labels: pa.Table | None = None) -> list[RunLabel]:
    """One :class:`RunLabel` per ``(run_id, source_path)``, merging the sources in rank order.

    ``labels``: the ``labels`` view's rows (None when the store has no labelling tables).
    """
    by_run: dict[str, Mapping[str, Any]] = {}
    if labels is not None:
        for row in labels.to_pylist():
            by_run[str(row["run_id"])] = row
    out: list[RunLabel] = []
    for run_id, source_path in runs:
        merged: dict[str, Any] = {}
        source: LabelSource = "none"
        outcome_source: LabelSource | None = None
        ranked: list[tuple[LabelSource, dict[str, Any]]] = [
            ("labels", _from_row(by_run.get(run_id, {}))),
            ("truth", labels_from_truth(source_path)),
            ("name", dict(labels_from_name(source_path))),
        ]
        for name, fields in ranked:
            if fields and source == "none":
                source = name
            if "outcome" in fields and outcome_source is None:
                outcome_source = name
            for key, value in fields.items():
                merged.setdefault(key, value)
        out.append(RunLabel(
            run_id=run_id, terrain=merged.get("terrain"), rock=merged.get("rock"),
            outcome=merged.get("outcome"),
            valid=bool(merged.get("valid", True)), window_start_ns=merged.get("window_start_ns"),
            window_end_ns=merged.get("window_end_ns"), label_source=source, outcome_source=outcome_source,
        ))
    return out


def labels_table(labels: list[RunLabel]) -> pa.Table:
    """The resolved labels as an Arrow table with :data:`LABEL_COLUMNS`."""
    return pa.table({
        "run_id": pa.array([lb.run_id for lb in labels], pa.string()),
        "terrain": pa.array([lb.terrain for lb in labels], pa.string()),
        "rock": pa.array([lb.rock for lb in labels], pa.string()),
        "outcome": pa.array([lb.outcome for lb in labels], pa.string()),
        "valid": pa.array([lb.valid for lb in labels], pa.bool_()),
        "window_start_ns": pa.array([lb.window_start_ns for lb in labels], pa.int64()),
        "window_end_ns": pa.array([lb.window_end_ns for lb in labels], pa.int64()),
        "label_source": pa.array([lb.label_source for lb in labels], pa.string()),
        "outcome_source": pa.array([lb.outcome_source for lb in labels], pa.string()),
    })
