"""The runs the report lists as left out by a stage: found from what the stages wrote, merged with the
ones the caller and the sections name."""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field

__all__ = ["SkipKey", "StageOutputs", "find_skipped", "merge_skipped"]

SkipKey = tuple[str, str]
"""``(run_id, stage)``."""


@dataclass(frozen=True)
class StageOutputs:
    """What the stages after ingest left for the selected runs. ``fit_skipped``: run id -> why the
    model's fit left it out; ``push_done`` / ``features_done``: the runs with push events under
    ``push_hash`` / features under ``features_hash``; ``with_force``: the selected runs with wrench
    samples; ``failed_replays``: ``(run_id, message)`` of failed replays, by run id and parameters.
    None: not known (the hash is not set, or the store has no such table)."""

    fit_skipped: Mapping[str, str] = field(default_factory=dict)
    push_hash: str | None = None
    push_done: Collection[str] | None = None
    with_force: Sequence[str] | None = None
    features_hash: str | None = None
    features_done: Collection[str] | None = None
    failed_replays: Sequence[tuple[str, str]] | None = None


def find_skipped(run_ids: Sequence[str], stages: StageOutputs) -> dict[SkipKey, str]:
    """``(run_id, stage)`` -> why, for the selected ``run_ids`` the model's fit left out, those
    without the push events or the features other runs have (when any run has them), and failed
    replays (the first reason per run and stage)."""
    found: dict[SkipKey, str] = {}
    selected = set(run_ids)
    for run, why in sorted(stages.fit_skipped.items()):
        if run in selected:
            found.setdefault((run, "fit"), why)
    fitted = {run for run, stage in found if stage == "fit"}
    if stages.push_done and stages.with_force is not None:
        for run in stages.with_force:
            if run not in stages.push_done and run not in fitted:
                found.setdefault(
                    (run, "push_events"),
                    f"no push events under push config {stages.push_hash} (the detection failed or was not "
                    "run; see `workbench push-events`)",
                )
    if stages.features_done:
        for run in run_ids:
            if run not in stages.features_done:
                found.setdefault(
                    (run, "features"),
                    f"no obstacle features under feature config {stages.features_hash} (computing them "
                    "failed or was not run; see `workbench features`)",
                )
    for run, message in stages.failed_replays or ():
        found.setdefault((run, "replay"), message)
    return found


def merge_skipped(
    given: Sequence[tuple[str, str, str]], *found: Mapping[SkipKey, str]
) -> tuple[tuple[str, str, str], ...]:
    """``(run_id, stage, reason)`` sorted by run and stage: the ``given`` ones (the caller's), then
    those of ``found`` in order, the first reason per run and stage kept."""
    rows = {(run, stage): why for run, stage, why in given}
    for part in found:
        for key, why in part.items():
            rows.setdefault(key, why)
    return tuple((run, stage, why) for (run, stage), why in sorted(rows.items()))
