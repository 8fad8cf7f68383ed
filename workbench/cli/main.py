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

from workbench import __version__
from workbench.app.config import FRAMES_PER_TASK_DEFAULT
from workbench.cli.cmdline import Argument, CommandLineError, Exit, Group, Option, echo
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

app = Group(
    name="workbench",
    help="Rock Pushability Workbench: ingest robot bags, compute features, learn pushability.",
    no_args_is_help=True,
)



def _version(value: bool) -> None:
    if value:
        echo(f"workbench {__version__}")
        raise Exit(0)


@app.callback()
def _root(
    traceback: Annotated[bool, Option("--traceback", help="Show full tracebacks on errors.")] = False,
    version: Annotated[bool, Option("--version", callback=_version, is_eager=True,
                                    help="Print the version and exit.")] = False,
) -> None:
    """Rock Pushability Workbench."""


@app.command()
def ingest(
    paths: Annotated[list[Path], Argument(help="Bags, rosbag2 folders, or folders to search.")],
    store: StoreOpt = DEFAULT_STORE,
    topics: Annotated[list[str] | None, Option("--topics", help="Topics to ingest (repeatable; "
                                               "default: every PointCloud2 and WrenchStamped).")]
    = None,
    config: Annotated[Path | None, Option("--config", help="TOML config ([ingest] section).")]
    = None,
    jobs: Annotated[int, Option("--jobs", min=1, help="Worker processes.")] = 1,
    force: Annotated[bool, Option("--force", help="Re-ingest inputs already in the store.")] = False,
    no_features: Annotated[bool, Option("--no-features",
                                        help="Store decoded data only; compute features later.")]
    = False,
    profile: Annotated[str | None, Option("--profile", help="Feature profile: paper (default) or "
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
                              on_result=lambda r: echo(status_line(r)))
    damaged = f" ({batch.n_damaged} damaged, partly read)" if batch.n_damaged else ""
    echo(f"{batch.n_stored} of {len(batch.results)} input(s) stored in {store}{damaged}")
    return exit_status(batch.outcome)


@app.command()
def features(
    store: StoreOpt = DEFAULT_STORE,
    runs_: Annotated[list[str] | None,
                     Option("--runs", help=f"Runs (default: every run). {_RUNS_HELP}")] = None,
    config: Annotated[Path | None, Option("--config", help="TOML config ([features], [frames]).")]
    = None,
    profile: Annotated[str | None, Option("--profile", help="paper (default) or study-code.")]
    = None,
    force: Annotated[bool, Option("--force", help="Recompute features that exist.")] = False,
    jobs: Annotated[int, Option("--jobs", min=1, help="Worker processes.")] = 1,
    frames_per_task: Annotated[int, Option("--frames-per-task", min=0, help="With --jobs > 1 or --cluster, a "
                                           "run with more frames is computed by batches of about this many "
                                           "frames, side by side (0: one task per run).")]
    = FRAMES_PER_TASK_DEFAULT,
    cluster: ClusterOpt = None,
) -> int:
    """Compute perception features (the obstacles table) for stored runs, re-reading their bags.

    A run whose features cannot be computed is a SKIPPED line (exit 3; 1 when every run failed)."""
    from workbench.app.cluster import cluster_address
    from workbench.app.perception import compute_features, load_perception_config, skipped_features
    from workbench.cli.output import feature_line
    from workbench.cli.progress import feedback

    cfg = load_perception_config(config, profile)
    echo(f"feature config {cfg.key}")
    with feedback():
        results = compute_features(store, cfg, split_list(runs_), force=force, jobs=jobs,
                                   frames_per_task=frames_per_task, cluster=cluster_address(cluster, config),
                                   on_result=lambda r: echo(feature_line(r)))
    skipped = skipped_features(results)
    echo_skipped(skipped)
    return skipped_status(skipped, len(results) - len(skipped))


@app.command()
def info(
    paths: Annotated[list[Path], Argument(help="Bags, rosbag2 folders, or folders to search.")],
    json_out: Annotated[bool, Option("--json", help="Print a JSON array, one object per bag.")]
    = False,
) -> int:
    """Describe bags like `rosbag info`: format, storage, compression, duration, topics, health."""
    from workbench.app.info import BagFailure, BagInfo, describe_bags
    from workbench.cli.output import bag_text, echo_json

    def show(entry: BagInfo | BagFailure) -> None:
        if isinstance(entry, BagFailure):
            echo_err(f"FAILED   {entry.message}")
        elif not json_out:
            echo(bag_text(entry))

    report = describe_bags(paths, on_bag=show)
    if json_out:
        echo_json([bi.as_dict() for bi in report.infos])
    return exit_status(report.outcome)


@app.command()
def runs(
    store: StoreOpt = DEFAULT_STORE,
    json_out: Annotated[bool, Option("--json", help="Print a JSON array of run objects.")] = False,
) -> int:
    """List the runs in the store: short id, bag name, source, extent and health (--json: full ids)."""
    from workbench.app.catalog import list_runs

    table = list_runs(store, short_ids=not json_out)
    echo(format_table(table, "json" if json_out else "table"))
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
    sql: Annotated[str, Argument(help="DuckDB SQL; tables are views by their names.")],
    store: StoreOpt = DEFAULT_STORE,
    fmt: Annotated[OutFormat, Option("--format", help="table, csv or json.")] = OutFormat.table,
    allow_write: Annotated[bool, Option(
        "--allow-write", help="Run any DuckDB statement (COPY TO, ATTACH, INSTALL, files anywhere). "
        "Risky: it can overwrite or empty the store's own files.")] = False,
) -> int:
    """Run SQL over the store's tables (runs, topics, frames, wrench, obstacles, push_events, labels, ...);
    run_names has each run's short_id and bag name (join it on run_id).

    Read-only by default: statements that write files, attach databases, install extensions or read
    files outside the store are refused (exit 2)."""
    from workbench.app.catalog import run_query

    echo(format_table(run_query(store, sql, allow_write=allow_write), fmt.value))
    return EXIT_OK


@app.command()
def export(
    table: Annotated[str, Argument(help="Table name, e.g. frames.")],
    out: Annotated[Path, Option("--out", help="Output file, in the format its suffix names "
                                              f"({suffix_help()}).")],
    store: StoreOpt = DEFAULT_STORE,
    fmt: Annotated[FileFormat | None, Option(
        "--format", help="parquet, csv or json, whatever the suffix of --out (default: from the suffix).")]
    = None,
    runs_: Annotated[list[str] | None, Option("--runs", help=f"Only these runs' rows. {_RUNS_HELP}")]
    = None,
) -> int:
    """Write one table of the store (or the rows of --runs) to a file: Parquet, CSV or a JSON array of
    rows, as the suffix of --out (or --format) says."""
    from workbench.app.catalog import export_table
    from workbench.core import format_for

    kind = format_for(out, fmt.value if fmt else None)  # a usage error before anything is read
    n = export_table(store, table, fmt.value if fmt else None, out, runs=split_list(runs_))
    echo(f"wrote {n} rows of {table} to {out} ({kind})")
    return EXIT_OK


class SimFormat(enum.StrEnum):
    """Bag formats ``workbench simulate`` writes."""

    ros1 = "ros1"
    ros2_sqlite3 = "ros2-sqlite3"
    ros2_mcap = "ros2-mcap"
    mcap = "mcap"


@app.command()
def simulate(
    out: Annotated[Path, Option("--out", help="Folder for the bags and truth sidecars.")],
    runs_: Annotated[int, Option("--runs", min=1, help="Number of experiments.")] = 90,
    fmt: Annotated[SimFormat, Option("--format", help="Bag format.")] = SimFormat.ros2_mcap,
    seed: Annotated[int, Option("--seed", help="Campaign seed (same seed, same bytes).")] = 0,
    config: Annotated[Path | None, Option("--config", help="TOML config ([sim] section).")]
    = None,
    jobs: Annotated[int, Option("--jobs", min=1, help="Worker processes.")] = 1,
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
                             on_done=lambda i, p: echo(f"run {i:3d}  {p}"))
    echo(f"wrote {len(paths)} bag(s) to {out}")
    return EXIT_OK


@app.command()
def demo(
    runs_: Annotated[int, Option("--runs", min=1, help="Number of simulated experiments.")] = 90,
    out: Annotated[Path, Option("--out", help="Output folder.")] = Path("reports/demo"),
    jobs: Annotated[int, Option("--jobs", min=1, help="Worker processes.")] = 2,
    seed: Annotated[int, Option("--seed", help="Campaign seed.")] = 0,
    fresh: Annotated[bool, Option("--fresh", help="Delete a previous demo's bags and store first "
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
                       on_stage=lambda s: echo(f"== {s}"),
                       on_done=lambda i, p: echo(f"run {i:3d}  {p}"),
                       on_result=lambda r: echo(status_line(r)))
    echo(demo_text(res))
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
    app.add_group(cmd_label.label_app, name="label")
    app.add_group(cmd_config.config_app, name="config")


_register_commands()


def main(argv: list[str] | None = None) -> None:
    """Console entry point: run the command and exit with its status.

    Usage errors (unknown command or option, a bad value) print the usage line and the reason and
    exit 2; :class:`~workbench.core.WorkbenchError` prints one line and exits with its code;
    ``--traceback`` (or ``WORKBENCH_TRACEBACK=1``) re-raises either instead."""
    args = list(sys.argv[1:] if argv is None else argv)
    show_traceback = "--traceback" in args or os.environ.get("WORKBENCH_TRACEBACK") == "1"
    try:
        rv = app.run(args, prog="workbench")
    except Exit as exc:
        code = exc.exit_code
    except CommandLineError as exc:
        if show_traceback:
            raise
        exc.show()
        code = exc.exit_code
    except WorkbenchError as exc:
        if show_traceback:
            raise
        echo_err(f"workbench: error: {exc}")
        code = exc.exit_code
    except KeyboardInterrupt:
        echo_err("workbench: interrupted")
        code = 130
    except BrokenPipeError:  # the reader went away (``workbench query ... | head``): nothing to say
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so that the flush at exit does not complain again
        code = EXIT_OK
    else:
        code = rv if isinstance(rv, int) else EXIT_OK
    sys.exit(code)
