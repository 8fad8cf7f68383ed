"""The ``workbench`` command: argv -> config -> app use case -> exit status.

Exit codes: 0 success, 1 failure, 2 usage error, 3 finished but some input was damaged and only
partly read. One boundary (:func:`main`) turns :class:`~workbench.core.WorkbenchError` into a
one-line message; ``--traceback`` re-raises instead. Heavy modules are imported inside commands
so that ``workbench --help`` answers at once.
"""

from __future__ import annotations

import enum
import os
import sys
from pathlib import Path
from typing import Annotated

import typer

from workbench import __version__
from workbench.cli.common import (
    DEFAULT_STORE,
    EXIT_OK,
    ClusterOpt,
    StoreOpt,
    echo_err,
    exit_status,
    format_table,
    split_list,
)
from workbench.cli.skipped import echo_skipped, skipped_status
from workbench.core.errors import WorkbenchError
from workbench.core.formats import suffix_help

__all__ = ["app", "main"]


_RUNS_HELP = ("Repeatable or comma-separated; a run is named by its id, a unique id prefix, its bag name "
             "(with or without the suffix) or the bag's path.")

app = typer.Typer(
    name="workbench",
    help="Rock Pushability Workbench: ingest robot bags, compute features, learn pushability.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)



def _version(value: bool) -> None:
    if value:
        typer.echo(f"workbench {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    traceback: Annotated[bool, typer.Option("--traceback", help="Show full tracebacks on errors.")] = False,
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """Rock Pushability Workbench."""


@app.command()
def ingest(
    paths: Annotated[list[Path], typer.Argument(help="Bags, rosbag2 folders, or folders to search.")],
    store: StoreOpt = DEFAULT_STORE,
    topics: Annotated[list[str] | None, typer.Option("--topics", help="Topics to ingest (repeatable; "
                                                     "default: every PointCloud2 and WrenchStamped).")]
    = None,
    config: Annotated[Path | None, typer.Option("--config", help="TOML config ([ingest] section).")]
    = None,
    jobs: Annotated[int, typer.Option("--jobs", min=1, help="Worker processes.")] = 1,
    force: Annotated[bool, typer.Option("--force", help="Re-ingest inputs already in the store.")] = False,
    no_features: Annotated[bool, typer.Option("--no-features",
                                              help="Store decoded data only; compute features later.")]
    = False,
    profile: Annotated[str | None, typer.Option("--profile", help="Feature profile: paper (default) or "
                                                "study-code (the published code's parameters).")]
    = None,
    cluster: ClusterOpt = None,
) -> int:
    """Read bags into the store: runs, topics, frames, wrench, tf, poses and a viewing copy of clouds."""
    from workbench.app.cluster import cluster_address
    from workbench.app.intake import ingest_inputs, load_ingest_setup
    from workbench.cli.output import status_line
    from workbench.cli.progress import feedback

    setup = load_ingest_setup(config, topics=split_list(topics) if topics else None, profile=profile,
                              features=not no_features)
    with feedback():
        batch = ingest_inputs(paths, store, setup, force=force, jobs=jobs,
                              cluster=cluster_address(cluster, config),
                              on_result=lambda r: typer.echo(status_line(r)))
    damaged = f" ({batch.n_damaged} damaged, partly read)" if batch.n_damaged else ""
    typer.echo(f"{batch.n_stored} of {len(batch.results)} input(s) stored in {store}{damaged}")
    return exit_status(batch.outcome)


@app.command()
def features(
    store: StoreOpt = DEFAULT_STORE,
    runs_: Annotated[list[str] | None,
                     typer.Option("--runs", help=f"Runs (default: every run). {_RUNS_HELP}")] = None,
    config: Annotated[Path | None, typer.Option("--config", help="TOML config ([features], [frames]).")]
    = None,
    profile: Annotated[str | None, typer.Option("--profile", help="paper (default) or study-code.")]
    = None,
    force: Annotated[bool, typer.Option("--force", help="Recompute features that exist.")] = False,
    cluster: ClusterOpt = None,
) -> int:
    """Compute perception features (the obstacles table) for stored runs, re-reading their bags.

    A run whose features cannot be computed is a SKIPPED line (exit 3; 1 when every run failed)."""
    from workbench.app.cluster import cluster_address
    from workbench.app.perception import compute_features, load_perception_config, skipped_features
    from workbench.cli.output import feature_line
    from workbench.cli.progress import feedback

    cfg = load_perception_config(config, profile)
    typer.echo(f"feature config {cfg.key}")
    with feedback():
        results = compute_features(store, cfg, split_list(runs_), force=force,
                                   cluster=cluster_address(cluster, config),
                                   on_result=lambda r: typer.echo(feature_line(r)))
    skipped = skipped_features(results)
    echo_skipped(skipped)
    return skipped_status(skipped, len(results) - len(skipped))


@app.command()
def info(
    paths: Annotated[list[Path], typer.Argument(help="Bags, rosbag2 folders, or folders to search.")],
    json_out: Annotated[bool, typer.Option("--json", help="Print a JSON array, one object per bag.")]
    = False,
) -> int:
    """Describe bags like `rosbag info`: format, storage, compression, duration, topics, health."""
    from workbench.app.info import BagFailure, BagInfo, describe_bags
    from workbench.cli.output import bag_text, echo_json

    def show(entry: BagInfo | BagFailure) -> None:
        if isinstance(entry, BagFailure):
            echo_err(f"FAILED   {entry.message}")
        elif not json_out:
            typer.echo(bag_text(entry))

    report = describe_bags(paths, on_bag=show)
    if json_out:
        echo_json([bi.as_dict() for bi in report.infos])
    return exit_status(report.outcome)


@app.command()
def runs(
    store: StoreOpt = DEFAULT_STORE,
    json_out: Annotated[bool, typer.Option("--json", help="Print a JSON array of run objects.")] = False,
) -> int:
    """List the runs in the store: short id, bag name, source, extent and health (--json: full ids)."""
    from workbench.app.catalog import list_runs

    table = list_runs(store, short_ids=not json_out)
    typer.echo(format_table(table, "json" if json_out else "table"))
    return EXIT_OK


class OutFormat(enum.StrEnum):
    """Output formats of ``workbench query``."""

    table = "table"
    csv = "csv"
    json = "json"


class FileFormat(enum.StrEnum):
    """File formats of ``workbench export`` (``--format``; without it the suffix of ``--out`` says)."""

    parquet = "parquet"
    csv = "csv"
    json = "json"


@app.command()
def query(
    sql: Annotated[str, typer.Argument(help="DuckDB SQL; tables are views by their names.")],
    store: StoreOpt = DEFAULT_STORE,
    fmt: Annotated[OutFormat, typer.Option("--format", help="table, csv or json.")] = OutFormat.table,
    allow_write: Annotated[bool, typer.Option(
        "--allow-write", help="Run any DuckDB statement (COPY TO, ATTACH, INSTALL, files anywhere). "
        "Risky: it can overwrite or empty the store's own files.")] = False,
) -> int:
    """Run SQL over the store's tables (runs, topics, frames, wrench, obstacles, push_events, labels, ...);
    run_names has each run's short_id and bag name (join it on run_id).

    Read-only by default: statements that write files, attach databases, install extensions or read
    files outside the store are refused (exit 2)."""
    from workbench.app.catalog import run_query

    typer.echo(format_table(run_query(store, sql, allow_write=allow_write), fmt.value))
    return EXIT_OK


@app.command()
def export(
    table: Annotated[str, typer.Argument(help="Table name, e.g. frames.")],
    out: Annotated[Path, typer.Option("--out", help="Output file, in the format its suffix names "
                                                    f"({suffix_help()}).")],
    store: StoreOpt = DEFAULT_STORE,
    fmt: Annotated[FileFormat | None, typer.Option(
        "--format", help="parquet, csv or json, whatever the suffix of --out (default: from the suffix).")]
    = None,
    runs_: Annotated[list[str] | None, typer.Option("--runs", help=f"Only these runs' rows. {_RUNS_HELP}")]
    = None,
) -> int:
    """Write one table of the store (or the rows of --runs) to a file: Parquet, CSV or a JSON array of
    rows, as the suffix of --out (or --format) says."""
    from workbench.app.catalog import export_table
    from workbench.core import format_for

    kind = format_for(out, fmt.value if fmt else None)  # a usage error before anything is read
    n = export_table(store, table, fmt.value if fmt else None, out, runs=split_list(runs_))
    typer.echo(f"wrote {n} rows of {table} to {out} ({kind})")
    return EXIT_OK


class SimFormat(enum.StrEnum):
    """Bag formats ``workbench simulate`` writes."""

    ros1 = "ros1"
    ros2_sqlite3 = "ros2-sqlite3"
    ros2_mcap = "ros2-mcap"
    mcap = "mcap"


@app.command()
def simulate(
    out: Annotated[Path, typer.Option("--out", help="Folder for the bags and truth sidecars.")],
    runs_: Annotated[int, typer.Option("--runs", min=1, help="Number of experiments.")] = 90,
    fmt: Annotated[SimFormat, typer.Option("--format", help="Bag format.")] = SimFormat.ros2_mcap,
    seed: Annotated[int, typer.Option("--seed", help="Campaign seed (same seed, same bytes).")] = 0,
    config: Annotated[Path | None, typer.Option("--config", help="TOML config ([sim] section).")]
    = None,
    jobs: Annotated[int, typer.Option("--jobs", min=1, help="Worker processes.")] = 1,
    cluster: ClusterOpt = None,
) -> int:
    """Simulate a pushing campaign in MuJoCo and write it as real bags with ground-truth sidecars."""
    from workbench.app.cluster import cluster_address
    from workbench.app.simulate import load_sim_config
    from workbench.app.simulate import simulate as run_simulate
    from workbench.cli.progress import feedback

    cfg = load_sim_config(config)
    with feedback():
        paths = run_simulate(runs_, out, fmt.value, seed, cfg, jobs, cluster=cluster_address(cluster, config),
                             on_done=lambda i, p: typer.echo(f"run {i:3d}  {p}"))
    typer.echo(f"wrote {len(paths)} bag(s) to {out}")
    return EXIT_OK


@app.command()
def demo(
    runs_: Annotated[int, typer.Option("--runs", min=1, help="Number of simulated experiments.")] = 90,
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("reports/demo"),
    jobs: Annotated[int, typer.Option("--jobs", min=1, help="Worker processes.")] = 2,
    seed: Annotated[int, typer.Option("--seed", help="Campaign seed.")] = 0,
    fresh: Annotated[bool, typer.Option("--fresh", help="Delete a previous demo's bags and store first "
                                                       "(a folder with the same campaign is reused).")]
    = False,
) -> int:
    """The main job on built-in data: simulate a campaign, ingest it, label it from the simulator's
    truth, fit the model and render the report."""
    from workbench.app.outcome import ingest_outcome
    from workbench.app.simulate import run_demo
    from workbench.cli.output import demo_text, status_line
    from workbench.cli.progress import feedback

    with feedback(item_lines=("report", "render")):  # the bags print their own lines
        res = run_demo(runs_, out, seed=seed, jobs=jobs, fresh=fresh,
                       on_stage=lambda s: typer.echo(f"== {s}"),
                       on_done=lambda i, p: typer.echo(f"run {i:3d}  {p}"),
                       on_result=lambda r: typer.echo(status_line(r)))
    typer.echo(demo_text(res))
    for line in res.fit_warnings:
        echo_err(f"warning: {line}")
    echo_skipped(res.skipped)
    return exit_status(ingest_outcome(res.ingest_results, skipped=res.skipped, warnings_partial=True))


def _register_commands() -> None:
    from workbench.cli import cmd_check, cmd_config, cmd_inspect, cmd_label, cmd_model, cmd_replay, cmd_report
    from workbench.cli.cmd_export import register as register_export

    cmd_model.register(app)
    cmd_inspect.register(app)
    cmd_check.register(app)
    cmd_report.register(app)
    cmd_replay.register(app)
    register_export(app)
    app.add_typer(cmd_label.label_app, name="label")
    app.add_typer(cmd_config.config_app, name="config")


_register_commands()


def _click_exception_type() -> type[Exception]:
    """The base of the usage errors that typer's parser raises (``ClickException``).

    Found from ``typer.BadParameter``, a public name in every typer release: before 0.2x it is click's
    own class, later typer bundles a private copy of click whose classes are not click's (so a handler
    for ``click.ClickException`` would never match and every usage error became a traceback)."""
    for cls in typer.BadParameter.__mro__:
        if cls.__name__ == "ClickException":
            return cls
    return typer.BadParameter  # pragma: no cover (every typer has a ClickException base)


def main(argv: list[str] | None = None) -> None:
    """Console entry point: run the command and exit with its status.

    Usage errors (unknown command or option, a bad value) print the usage line and the reason and
    exit 2; :class:`~workbench.core.WorkbenchError` prints one line and exits with its code;
    ``--traceback`` (or ``WORKBENCH_TRACEBACK=1``) re-raises either instead."""
    args = list(sys.argv[1:] if argv is None else argv)
    show_traceback = "--traceback" in args or os.environ.get("WORKBENCH_TRACEBACK") == "1"
    command = typer.main.get_command(app)
    click_exception = _click_exception_type()
    try:
        rv = command.main(args=args, prog_name="workbench", standalone_mode=False)
    except typer.Exit as exc:
        code = exc.exit_code
    except typer.Abort:
        echo_err("workbench: aborted")
        code = 130
    except WorkbenchError as exc:
        if show_traceback:
            raise
        echo_err(f"workbench: error: {exc}")
        code = exc.exit_code
    except KeyboardInterrupt:
        echo_err("workbench: interrupted")
        code = 130
    except Exception as exc:
        if not isinstance(exc, click_exception) or show_traceback:
            raise
        exc.show()  # type: ignore[attr-defined]
        code = int(exc.exit_code)  # type: ignore[attr-defined]
    else:
        code = rv if isinstance(rv, int) else EXIT_OK
    sys.exit(code)
