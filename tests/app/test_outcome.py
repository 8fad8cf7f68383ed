"""How a use case ended: ok, partial (damaged input, skipped runs) or failed."""

from __future__ import annotations

from pathlib import Path

from workbench.app.faults import SkippedRun
from workbench.app.ingest import IngestResult
from workbench.app.outcome import ingest_outcome, skipped_outcome

SKIP = (SkippedRun("r1", "fit", "no force data"),)


def test_skipped_runs_make_a_partial_outcome_and_all_of_them_a_failure() -> None:
    assert skipped_outcome(()) == "ok"
    assert skipped_outcome(SKIP) == "partial"
    assert skipped_outcome(SKIP, n_done=2) == "partial"
    assert skipped_outcome(SKIP, n_done=0) == "failed"


def test_a_failed_input_fails_the_batch_and_a_damaged_one_makes_it_partial() -> None:
    ok = IngestResult(Path("a.bag"), "ingested", "r1")
    warned = IngestResult(Path("b.bag"), "ingested", "r2", warnings=("a gap in /ft",))
    damaged = IngestResult(Path("c.bag"), "damaged", "r3")
    failed = IngestResult(Path("d.bag"), "failed", message="not a bag")
    assert ingest_outcome([ok, warned]) == "ok"
    assert ingest_outcome([ok, warned], warnings_partial=True) == "partial"
    assert ingest_outcome([ok, damaged]) == "partial"
    assert ingest_outcome([ok], skipped=SKIP) == "partial"
    assert ingest_outcome([damaged, failed]) == "failed"
