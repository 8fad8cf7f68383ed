"""``workbench export-mcap``: runs as Foxglove MCAP files (or Rerun recordings) for the viewers.

Parameters -> :class:`~workbench.app.export.ExportSetup` -> :func:`~workbench.app.export.export_runs`
-> a line per file and the exit status; errors go to the one boundary in :mod:`workbench.cli.main`.
"""

from __future__ import annotations

import enum
from pathlib import Path
from typing import Annotated

from workbench.cli.cmdline import Argument, Group, Option, echo
from workbench.cli.common import DEFAULT_STORE, StoreOpt, echo_err
from workbench.cli.skipped import echo_skipped, skipped_status

__all__ = ["register"]


class ViewerFormat(enum.StrEnum):
    """What ``export-mcap`` writes."""

    mcap = "mcap"
    rrd = "rrd"


RunsArg = Annotated[list[str], Argument(help=(
    "Runs to export, each a run id, a unique id prefix, the bag name (with or without the suffix) or the "
    "bag's path."))]
OutOpt = Annotated[Path, Option("--out", help="Folder for the files (one per run, named after its bag) "
                                             "and the Foxglove layout.")]
FullOpt = Annotated[bool, Option("--full", help=(
    "Read the clouds again from the bags at full resolution (default: the store's viewing copy)."))]
FormatOpt = Annotated[ViewerFormat, Option("--format", help=(
    "mcap (Foxglove's well-known schemas) or rrd (a Rerun recording; needs the 'rerun' extra)."))]


def export_mcap(runs: RunsArg, out: OutOpt, store: StoreOpt = DEFAULT_STORE, full: FullOpt = False,
                fmt: FormatOpt = ViewerFormat.mcap) -> int:
    """Write each run's clouds (coloured by obstacle), obstacle boxes, normals and labels, tf, force and push
    events as an MCAP file for Foxglove (or a Rerun recording), with a Foxglove layout beside them."""
    from workbench.app.export import ExportSetup, export_runs

    setup = ExportSetup(runs=tuple(runs), out=out, fmt=fmt.value, full=full)
    res = export_runs(store, setup, on_run=lambda r: echo(
        f"wrote {r.path}  frames={r.n_frames} points={r.n_points} force={r.n_force}"))
    for item in res.exported:
        for note in item.notes:
            echo_err(f"note: {item.name}: {note}")
    if res.layout is not None:
        echo(f"wrote {res.layout} (Foxglove: Layouts -> Import from file)")
    echo_skipped(res.skipped)
    return skipped_status(res.skipped, len(res.exported))


def register(app: Group) -> None:
    """Add ``export-mcap`` to ``app``."""
    app.command("export-mcap")(export_mcap)
