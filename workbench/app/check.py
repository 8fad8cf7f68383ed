"""The check use case: verify a store against its manifests and repair what can be recomputed.

:func:`check_store` runs :func:`workbench.store.verify_store` (every unit's manifest, table files,
row counts; the label and input databases). With ``repair`` each damaged unit is made again from
what its manifest recorded: a run is ingested again from its source bag with its recorded ingest
config (the run id is the content hash, so the same bag gives the same run), a run's features and
push events are computed again with their recorded configs. What cannot be made again (a source
that moved or changed, predictions and replays whose inputs are not in the store, a damaged label
database: labels are a person's work) is reported with what to do instead. Nothing is deleted
that cannot be rebuilt.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from workbench.app.config import IngestConfig
from workbench.app.ingest import ingest_one
from workbench.app.perception import PerceptionConfig, compute_features
from workbench.app.push import compute_push_events
from workbench.core import WorkbenchError, config_from_mapping, config_hash
from workbench.features import PushConfig
from workbench.store import Problem, StoreCheck, set_aside, verify_store
from workbench.store.inputs import InputCache
from workbench.store.layout import inputs_db, labels_db

__all__ = ["CheckReport", "Repair", "check_store"]


@dataclass(frozen=True)
class Repair:
    """What was done (or could not be done) about the problems of one unit."""

    unit: str
    done: bool
    message: str


@dataclass(frozen=True)
class CheckReport:
    """The first verification, the repairs made, and the verification after them."""

    before: StoreCheck
    repairs: tuple[Repair, ...]
    after: StoreCheck

    @property
    def ok(self) -> bool:
        return self.after.ok


def _unit_name(p: Problem) -> str:
    if p.run_id is None:
        return p.path.name
    return p.run_id if p.scope_key is None else f"{p.run_id}@{p.scope_key}"


def _source_of(root: Path, run_id: str, prov: dict[str, object]) -> Path | None:
    source = prov.get("source_path")
    if isinstance(source, str):
        return Path(source)
    found = InputCache(inputs_db(root), readonly=True).path_of(run_id)
    return Path(found) if found else None


def _ingest_features(root: Path, run_id: str) -> PerceptionConfig | None:
    """The feature config the run was ingested with (its ``runs`` row records the hash; when that
    file is the damaged one, the run's only features unit), so that the repaired row is the same."""
    import pyarrow.parquet as pq

    from workbench.store import Store

    store = Store.open(root, readonly=True)
    configs: dict[str, PerceptionConfig] = {}
    for key in store.feature_keys():
        if store.has_run(run_id, key):
            raw = store.manifest(run_id, key).get("provenance", {})
            feature_config = raw.get("feature_config") if isinstance(raw, dict) else None
            if isinstance(feature_config, dict):
                configs[key] = config_from_mapping(PerceptionConfig, feature_config,
                                                   "recorded feature config")
    try:
        recorded = pq.read_table(root / "runs" / run_id / "runs.parquet",
                                 columns=["features_config_hash"]).column(0)[0].as_py()
    except (OSError, ValueError, IndexError, KeyError):
        return next(iter(configs.values())) if len(configs) == 1 else None
    return None if recorded is None else configs.get(str(recorded))


def _repair_run(root: Path, run_id: str, prov: dict[str, object]) -> Repair:
    source = _source_of(root, run_id, prov)
    if source is None:
        return Repair(run_id, False, "its manifest does not say which bag it came from; ingest the bag "
                                     "again with --force")
    if not source.exists():
        return Repair(run_id, False, f"its source {source} is not there any more; ingest it from where it "
                                     "is now with --force")
    raw = prov.get("config")
    config = config_from_mapping(IngestConfig, raw, "recorded ingest config") if isinstance(raw, dict) \
        else IngestConfig()
    res = ingest_one(source, root, config, force=True, perception=_ingest_features(root, run_id))
    if res.run_id != run_id:
        why = res.message or f"it now has the content id {res.run_id}"
        return Repair(run_id, False, f"{source} is not the bag it was ingested from ({why}); left as is")
    return Repair(run_id, res.status in ("ingested", "damaged"),
                  f"ingested again from {source} ({res.status})")


def _repair_derived(root: Path, run_id: str, key: str, prov: dict[str, object]) -> Repair:
    unit = f"{run_id}@{key}"
    kind = prov.get("kind")
    recomputable = isinstance(prov.get("feature_config"), dict) or (
        kind == "push_events" and isinstance(prov.get("config"), dict))
    if recomputable:
        aside = set_aside(root, run_id, key)  # queries read every unit: a broken file would fail them
        unit += f" (the damaged copy is in {aside})"
    if isinstance(prov.get("feature_config"), dict):
        perception = config_from_mapping(PerceptionConfig, prov["feature_config"],  # type: ignore[arg-type]
                                         "recorded feature config")
        if perception.key != key:
            return Repair(unit, False, "its recorded feature config does not hash to its key; run "
                                       "'workbench features --force' with the config you used")
        [res] = compute_features(root, perception, [run_id], force=True)
        return Repair(unit, res.status == "computed", f"features computed again ({res.status}"
                                                      + (f": {res.message})" if res.message else ")"))
    if kind == "push_events" and isinstance(prov.get("config"), dict):
        push = config_from_mapping(PushConfig, prov["config"], "recorded push config")  # type: ignore[arg-type]
        if config_hash(push) != key:
            return Repair(unit, False, "its recorded push config does not hash to its key; run "
                                       "'workbench push-events --force' with the config you used")
        [pres] = compute_push_events(root, push, [run_id], force=True)
        if pres.status == "failed":
            return Repair(unit, False, f"push detection failed again: {pres.reason}")
        return Repair(unit, True, f"push events detected again ({pres.n_events} push(es))")
    if kind == "predictions":
        return Repair(unit, False, "predictions are made from a model file: run 'workbench predict' again")
    if "replay_params" in prov:
        return Repair(unit, False, "replays are made from the twin's parameters: run 'workbench replay' "
                                   "again")
    return Repair(unit, False, "its manifest does not say how it was made; delete "
                               f"features/{key}/{run_id} and compute it again")


def _repair(root: Path, problems: list[Problem]) -> Repair:
    first = problems[0]
    prov = next((p.provenance for p in problems if p.provenance), {})
    if first.run_id is None:
        if first.path == labels_db(root):
            return Repair(first.path.name, False, "the label database is damaged; labels are a person's work "
                                                  "and are not recomputed: restore it from a backup or a "
                                                  "'workbench label export'")
        if first.path == inputs_db(root):
            first.path.unlink()  # a cache of (path, size, mtime) -> run id: rebuilt by the next ingest
            return Repair(first.path.name, True, "removed (a cache; the next ingest rebuilds it)")
        return Repair(first.path.name, False, "not a unit this version knows how to repair")
    try:
        if first.scope_key is None:
            return _repair_run(root, first.run_id, prov)
        return _repair_derived(root, first.run_id, first.scope_key, prov)
    except WorkbenchError as err:
        return Repair(_unit_name(first), False, str(err))


def check_store(root: Path, *, repair: bool = False, deep: bool = False,
                on_repair: Callable[[Repair], None] | None = None) -> CheckReport:
    """Verify the store at ``root``; with ``repair`` recompute every damaged unit that can be."""
    from workbench.store import Store

    Store.open(root, readonly=True)  # a clear error for a folder that is not a store
    before = verify_store(root, deep=deep)
    repairs: list[Repair] = []
    if repair and before.problems:
        by_unit: dict[str, list[Problem]] = {}
        for p in before.problems:
            by_unit.setdefault(_unit_name(p), []).append(p)
        # runs before their derived units: features are computed from the run's frames
        for name in sorted(by_unit, key=lambda n: ("@" in n, n)):
            result = _repair(root, by_unit[name])
            repairs.append(result)
            if on_repair is not None:
                on_repair(result)
    after = verify_store(root, deep=deep) if repairs else before
    return CheckReport(before, tuple(repairs), after)
