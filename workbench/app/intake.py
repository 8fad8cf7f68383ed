"""The ingest command as one use case: its configs from one TOML file, the ingest, the batch summary.

:func:`load_ingest_setup` reads ``[ingest]`` (with the topics given on the command line), and unless
features are turned off ``[features]``/``[frames]`` (from a profile) and ``[push]``, in that order,
so that the first bad value is the one reported. :func:`ingest_inputs` runs
:func:`workbench.app.ingest.ingest` with them and returns an :class:`IngestBatch`: the per-input
results, how many were stored and how the batch ended (:data:`~workbench.app.outcome.Outcome`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from workbench.app.config import IngestConfig, load_ingest_config
from workbench.app.ingest import IngestResult, ingest
from workbench.app.outcome import Outcome, ingest_outcome
from workbench.core import UsageError

if TYPE_CHECKING:
    from workbench.app.perception import PerceptionConfig
    from workbench.features import PushConfig

__all__ = ["IngestBatch", "IngestSetup", "ingest_inputs", "load_ingest_setup"]


@dataclass(frozen=True)
class IngestSetup:
    """The configs of one ingest: what to read, and (None: decoded data only) the features and push
    events to compute on the way."""

    ingest: IngestConfig
    perception: PerceptionConfig | None = None
    push: PushConfig | None = None


def load_ingest_setup(path: Path | None, *, topics: Sequence[str] | None = None, profile: str | None = None,
                      features: bool = True) -> IngestSetup:
    """The configs of ``workbench ingest`` from the TOML file ``path`` (defaults when None).

    ``topics`` (unless None) replace ``[ingest] topics``; ``profile`` names the feature profile the
    ``[features]`` keys override; without ``features`` only ``[ingest]`` is read."""
    cfg = load_ingest_config(path, None if topics is None else {"topics": list(topics)})
    if not features:
        return IngestSetup(cfg)
    from workbench.app.perception import load_perception_config
    from workbench.app.push import load_push_config

    return IngestSetup(cfg, load_perception_config(path, profile), load_push_config(path))


@dataclass(frozen=True)
class IngestBatch:
    """The results of one ingest, in input order."""

    results: tuple[IngestResult, ...]

    @property
    def n_stored(self) -> int:
        """Inputs that are in the store now (ingested, already there, or damaged and partly read)."""
        return sum(r.status in ("ingested", "exists", "damaged") for r in self.results)

    @property
    def n_damaged(self) -> int:
        """Inputs stored as far as they could be read."""
        return sum(r.status == "damaged" for r in self.results)

    @property
    def outcome(self) -> Outcome:
        """``failed`` when an input could not be ingested, ``partial`` when one was damaged."""
        return ingest_outcome(self.results)


def ingest_inputs(paths: Sequence[Path], store_root: Path, setup: IngestSetup, *, force: bool = False,
                  jobs: int = 1, on_result: Callable[[IngestResult], None] | None = None,
                  cluster: str | None = None) -> IngestBatch:
    """Ingest every bag found under ``paths`` with ``setup`` (on the Dask ``cluster`` when given); a
    :class:`UsageError` when there is none."""
    results = ingest(paths, store_root, setup.ingest, force=force, jobs=jobs, perception=setup.perception,
                     push=setup.push, on_result=on_result, cluster=cluster)
    if not results:
        raise UsageError("no bag files found in " + ", ".join(map(str, paths)))
    return IngestBatch(tuple(results))
