"""``workbench report``: render the campaign report (HTML and/or PDF, figures, CSVs) of a store.

Parameters -> :class:`~workbench.app.report.ReportConfig` -> :func:`~workbench.app.report.make_report`;
matplotlib, DuckDB and the analysis layer are imported inside the command.
"""

from __future__ import annotations

import enum
from pathlib import Path
from typing import Annotated

from workbench.cli.cmdline import Group, Option, echo
from workbench.cli.common import DEFAULT_STORE, StoreOpt, split_list
from workbench.cli.skipped import echo_skipped, skipped_status

__all__ = ["register"]


class FormatChoice(enum.StrEnum):
    """Output formats of ``workbench report``."""

    html = "html"
    pdf = "pdf"
    both = "both"


def report(
    store: StoreOpt = DEFAULT_STORE,
    model: Annotated[str | None, Option(
        "--model", metavar="<model>", help="Model of the model sections: a model file, or the id (or a "
        "unique id prefix) of one of the store's models, see 'workbench models' (default: the store's "
        "latest model).")] = None,
    fmt: Annotated[FormatChoice, Option("--format", help="Output format.")] = FormatChoice.both,
    out: Annotated[
        Path | None, Option("--out", help="Output folder [default: reports/<store name>/].")
    ] = None,
    runs: Annotated[
        list[str] | None,
        Option("--runs", help="Runs: ids, id prefixes, bag names or paths (repeatable or "
                              "comma-separated)."),
    ] = None,
    where: Annotated[
        str | None,
        Option("--where", help="SQL condition on runs r and labels l, e.g. \"l.terrain = 'flat'\"."),
    ] = None,
    max_traces: Annotated[int, Option("--max-traces", help="Runs in the force-trace grids.")] = 12,
) -> int:
    """Render the report: campaign summary, force, model, perception, traces, VPP and replay sections.

    Runs a stage left out (the model's fit, push events, features, replays) are listed in the report
    and as SKIPPED lines, and the command exits 3."""
    from workbench.app.report import ReportConfig, make_report
    from workbench.cli.output import report_text
    from workbench.cli.progress import feedback

    config = ReportConfig(run_ids=tuple(split_list(runs)), where=where, max_traces=max_traces)
    with feedback(item_lines=True):  # a line per section built and per section drawn
        result = make_report(store, out, model_path=model, fmt=fmt.value, config=config)
    echo(report_text(result))
    echo_skipped(result.skipped)
    return skipped_status(result.skipped)


def register(app: Group) -> None:
    """Add ``report`` to ``app``."""
    app.command("report")(report)
