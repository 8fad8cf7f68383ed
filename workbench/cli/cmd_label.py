"""``workbench label``: label runs by hand from the command line, or serve the labelling page.

Runs are named by id, id prefix, bag name or path (the store's resolver). Errors become one line
through the CLI's boundary (bad values list the allowed ones; exit status 2). Registered in
:mod:`workbench.cli.main` with ``app.add_group(label_app, name="label")``.
"""

from __future__ import annotations

import enum
import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

from workbench.cli.cmdline import Argument, Group, Option, echo
from workbench.cli.common import DEFAULT_STORE, EXIT_OK, StoreOpt, echo_err, format_table

if TYPE_CHECKING:
    from workbench.app.label import ChangeReport

__all__ = ["label_app"]

label_app = Group(
    name="label",
    help="Label runs by hand (terrain, rock, outcome, valid, push window, note), with history and undo.",
    no_args_is_help=True,
)

RunArg = Annotated[str, Argument(help="Run id, a unique prefix of it, the bag name (with or without "
                                      "the suffix) or the bag's path.")]
ConfigOpt = Annotated[Path | None, Option("--config", help="TOML config; its [labels] section extends "
                                                           "the vocabulary.")]
AuthorOpt = Annotated[str | None, Option("--author", envvar="WORKBENCH_AUTHOR",
                                         help="Who the change is recorded for (default: login name).")]
JsonOpt = Annotated[bool, Option("--json", help="Print JSON.")]
DryRunOpt = Annotated[bool, Option("--dry-run", help="Show what would change; write nothing.")]

_LIST_COLUMNS = ("run_id", "name", "health", "terrain", "rock", "outcome", "valid", "window_start_s",
                 "window_end_s", "note")


class ExportFormat(enum.StrEnum):
    """Formats of ``label export``."""

    csv = "csv"
    json = "json"


def _author(author: str | None) -> str:
    from workbench.app.label import default_author

    return author or default_author()


def _show(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, tuple):
        return f"{value[0]}..{value[1]} ns"
    return str(value).lower() if isinstance(value, bool) else str(value)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _print_report(report: ChangeReport) -> None:
    for p in report.planned:
        echo(f"  {p.name:32}  {p.field:8} {_show(p.old)} -> {_show(p.new)}")
    n = len(report.planned)
    if n == 0:
        echo("no change")
        return
    verb = "would change" if report.dry_run else "changed"
    echo(f"{verb} {_plural(n, 'label')} of {_plural(report.n_runs, 'run')}")


@label_app.command("set")
def set_(
    run: RunArg,
    terrain: Annotated[str | None, Option("--terrain", help="flat, uphill, downhill, ...")] = None,
    rock: Annotated[str | None, Option("--rock", help="Rock id.")] = None,
    outcome: Annotated[str | None, Option("--outcome", help="moved, not_moved, unclear, ...")] = None,
    valid: Annotated[bool | None, Option("--valid/--invalid",
                                         help="Keep or exclude the run from fitting.")] = None,
    window: Annotated[tuple[str, str] | None, Option(
        "--window", help="Push window START END: seconds since the run's start, or integer ns with an 'ns' "
                         "suffix.")] = None,
    note: Annotated[str | None, Option("--note", help="Free-text note.")] = None,
    clear: Annotated[list[str] | None, Option("--clear", help="Unset a field (repeatable).")] = None,
    dry_run: DryRunOpt = False,
    store: StoreOpt = DEFAULT_STORE,
    config: ConfigOpt = None,
    author: AuthorOpt = None,
) -> int:
    """Set labels of one run; only the fields given change."""
    from workbench.app.label import SetRequest, set_labels

    if window is not None and all(w is None for w in window):
        window = None
    request = SetRequest(run, terrain=terrain, rock=rock, outcome=outcome, valid=valid, window=window,
                         note=note, clear=tuple(clear or ()))
    _print_report(set_labels(store, request, author=_author(author), config=config, dry_run=dry_run))
    return EXIT_OK


@label_app.command()
def show(run: RunArg, store: StoreOpt = DEFAULT_STORE, json_out: JsonOpt = False) -> int:
    """Show the current label of one run."""
    from workbench.app.label import show_label

    label = show_label(store, run)
    if json_out:
        echo(json.dumps(label, indent=1))
        return EXIT_OK
    width = max(len(k) for k in label)
    for key, value in label.items():
        echo(f"{key:{width}}  {'' if value is None else _show(value)}")
    return EXIT_OK


@label_app.command("list")
def list_(
    unlabelled: Annotated[bool, Option("--unlabelled",
                                       help="Only runs missing terrain, rock or outcome.")] = False,
    where: Annotated[str | None, Option("--where", help="SQL condition over the listed columns, e.g. "
                                                        "\"terrain = 'flat' AND NOT valid\".")] = None,
    store: StoreOpt = DEFAULT_STORE,
    json_out: JsonOpt = False,
) -> int:
    """List runs with their current labels."""
    from workbench.app.label import list_labels

    table = list_labels(store, unlabelled=unlabelled, where=where)
    if json_out:
        echo(format_table(table, "json"))
        return EXIT_OK
    echo(format_table(table.select(list(_LIST_COLUMNS)), "table"))
    done = sum(bool(v) for v in table.column("labelled").to_pylist())
    echo(f"{done} of {table.num_rows} listed run(s) labelled")
    return EXIT_OK


@label_app.command()
def history(
    run: Annotated[str | None, Argument(help="Run id, prefix or file name (default: all runs).")]
    = None,
    store: StoreOpt = DEFAULT_STORE,
    json_out: JsonOpt = False,
) -> int:
    """Show the label events of a run, oldest first: who changed what, when, from what."""
    from workbench.app.label import label_history

    events = label_history(store, run)
    if json_out:
        echo(json.dumps(events, indent=1))
        return EXIT_OK
    for e in events:
        undo = f"  (undo of #{e['undoes']})" if e["undoes"] is not None else ""
        echo(f"#{e['id']:<5} {e['at']}  {e['author']:12}  {e['name'] or e['run_id']}  {e['field']}: "
             f"{_show(e['previous'])} -> {_show(e['value'])}{undo}")
    echo(f"({_plural(len(events), 'event')})")
    return EXIT_OK


@label_app.command()
def undo(run: RunArg, store: StoreOpt = DEFAULT_STORE, author: AuthorOpt = None) -> int:
    """Revert the last change of a run (an undo is itself recorded; repeat to go further back)."""
    from workbench.app.label import undo_label

    report = undo_label(store, run, author=_author(author))
    for p in report.planned:
        echo(f"  {p.name:32}  {p.field:8} {_show(p.old)} -> {_show(p.new)}")
    echo(f"undid {_plural(len(report.planned), 'change')}")
    return EXIT_OK


@label_app.command("import")
def import_(
    file: Annotated[Path, Argument(help="CSV with run_id (or run) and label columns.")],
    dry_run: DryRunOpt = False,
    store: StoreOpt = DEFAULT_STORE,
    config: ConfigOpt = None,
    author: AuthorOpt = None,
) -> int:
    """Import labels from a CSV: all rows or none (empty cells leave a field as it is)."""
    from workbench.app.label import import_labels

    _print_report(import_labels(store, file, author=_author(author), config=config, dry_run=dry_run))
    return EXIT_OK


@label_app.command()
def export(
    out: Annotated[Path | None, Option(
        "--out", help="Output file, in the format its suffix names (.csv or .json) (default: standard "
        "output).")] = None,
    fmt: Annotated[ExportFormat | None, Option(
        "--format", help="csv or json, whatever the suffix of --out (default: from the suffix of --out; "
        "csv on standard output).")] = None,
    store: StoreOpt = DEFAULT_STORE,
) -> int:
    """Export the current labels of every run (CSV that 'label import' reads back, or a JSON array)."""
    from workbench.app.label import export_labels, export_labels_to
    from workbench.core import format_for

    if out is None:
        echo(export_labels(store, fmt.value if fmt else "csv")[0], nl=False)
        return EXIT_OK
    kind = format_for(out, fmt.value if fmt else None, formats=("csv", "json"))
    n = export_labels_to(store, out, "json" if kind == "json" else "csv")
    echo_err(f"wrote the labels of {n} run(s) to {out} ({kind})")
    return EXIT_OK


@label_app.command("from-names")
def from_names(
    pattern: Annotated[str, Option("--pattern", help="Name pattern, e.g. '{terrain}_{rock}_run{n}'.")],
    overwrite: Annotated[bool, Option("--overwrite", help="Replace fields that are set already.")]
    = False,
    dry_run: DryRunOpt = False,
    store: StoreOpt = DEFAULT_STORE,
    config: ConfigOpt = None,
    author: AuthorOpt = None,
) -> int:
    """Parse labels out of the runs' source file names (fields already set are kept)."""
    from workbench.app.label import labels_from_names

    res = labels_from_names(store, pattern, author=_author(author), config=config, dry_run=dry_run,
                            overwrite=overwrite)
    _print_report(res.report)
    echo(f"{res.matched} run name(s) matched the pattern, {len(res.unmatched)} did not"
         + (f": {', '.join(res.unmatched[:5])}" + (" ..." if len(res.unmatched) > 5 else "")
                  if res.unmatched else ""))
    return EXIT_OK


@label_app.command()
def serve(
    port: Annotated[int, Option("--port", help="TCP port (0: a free one).")] = 8765,
    host: Annotated[str, Option("--host", help="Address to bind (default: this machine only).")]
    = "127.0.0.1",
    allow_remote: Annotated[bool, Option("--allow-remote", help="Allow a --host other machines can "
                                                                "reach (the page has no login).")]
    = False,
    store: StoreOpt = DEFAULT_STORE,
    config: ConfigOpt = None,
    author: AuthorOpt = None,
) -> int:
    """Serve the labelling page (runs table, force trace, point cloud, label form with shortcuts)."""
    from workbench.app.label import serve_labels

    def ready(url: str) -> None:
        echo(f"Labelling page for {store}: {url}  (Ctrl-C to stop)")

    serve_labels(store, host=host, port=port, allow_remote=allow_remote, config=config,
                 author=f"{author}@web" if author else None, on_ready=ready, on_warning=echo_err)
    return EXIT_OK
