"""The ``workbench`` command: argv -> config -> app use case -> exit status.

Exit codes: 0 success, 1 failure, 2 usage error, 3 finished but some input was damaged and only
partly read. One boundary (:func:`main`) turns :class:`~workbench.core.WorkbenchError` into a
one-line message; ``--traceback`` re-raises instead. Heavy modules are imported inside commands
so that ``workbench --help`` answers at once.
"""

from __future__ import annotations

import enum
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from workbench import __version__
from workbench.cli.common import (
    DEFAULT_STORE,
    EXIT_DAMAGED,
    EXIT_FAILURE,
    EXIT_OK,
    StoreOpt,
    echo_err,
    format_table,
)
from workbench.core.errors import UsageError, WorkbenchError

if TYPE_CHECKING:

    from workbench.app.ingest import IngestResult

__all__ = ["app", "main"]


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


def _status_line(res: IngestResult) -> str:
    label = {"ingested": "ok", "exists": "exists", "damaged": "DAMAGED", "failed": "FAILED"}[res.status]
    if res.status == "failed":
        return f"{label:8} {res.message}"
    counts = f"frames={res.n_frames} wrench={res.n_wrench}"
    if res.n_obstacles is not None:
        counts += f" obstacles={res.n_obstacles}"
    if res.n_pushes is not None:
        counts += f" pushes={res.n_pushes}"
    read = f"read={res.n_read}" + (f"/{res.n_announced}" if res.n_announced is not None else "")
    head = f"{label:8} {res.path}  run={res.run_id}"
    if res.status == "exists":
        return f"{head}  {res.message}"
    tail = f"  {counts} {read} ({res.seconds:.1f} s)"
    if res.warnings:
        tail += "\n         warning: " + "\n         warning: ".join(res.warnings)
    return head + tail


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
) -> int:
    """Read bags into the store: runs, topics, frames, wrench, tf, poses and a viewing copy of clouds."""
    from workbench.app.config import load_ingest_config
    from workbench.app.ingest import ingest as run_ingest

    overrides: dict[str, Any] = {}
    if topics:
        overrides["topics"] = [t for item in topics for t in item.split(",") if t]
    cfg = load_ingest_config(config, overrides)
    perception = push = None
    if not no_features:
        from workbench.app.perception import load_perception_config
        from workbench.app.push import load_push_config

        perception = load_perception_config(config, profile)
        push = load_push_config(config)
    results = run_ingest(paths, store, cfg, force=force, jobs=jobs, perception=perception, push=push,
                         on_result=lambda r: typer.echo(_status_line(r)))
    if not results:
        raise UsageError("no bag files found in " + ", ".join(map(str, paths)))
    n_ok = sum(r.status in ("ingested", "exists", "damaged") for r in results)
    n_damaged = sum(r.status == "damaged" for r in results)
    typer.echo(f"{n_ok} of {len(results)} input(s) stored in {store}"
               + (f" ({n_damaged} damaged, partly read)" if n_damaged else ""))
    if any(r.status == "failed" for r in results):
        return EXIT_FAILURE
    if any(r.status == "damaged" for r in results):
        return EXIT_DAMAGED
    return EXIT_OK


@app.command()
def features(
    store: StoreOpt = DEFAULT_STORE,
    runs_: Annotated[list[str] | None, typer.Option("--runs", help="Run ids (default: every run).")]
    = None,
    config: Annotated[Path | None, typer.Option("--config", help="TOML config ([features], [frames]).")]
    = None,
    profile: Annotated[str | None, typer.Option("--profile", help="paper (default) or study-code.")]
    = None,
    force: Annotated[bool, typer.Option("--force", help="Recompute features that exist.")] = False,
) -> int:
    """Compute perception features (the obstacles table) for stored runs, re-reading their bags.

    A run whose features cannot be computed is a SKIPPED line (exit 3; 1 when every run failed)."""
    from workbench.app.perception import (
        FeatureRunResult,
        compute_features,
        load_perception_config,
        skipped_features,
    )
    from workbench.cli.skipped import echo_skipped, skipped_status

    cfg = load_perception_config(config, profile)
    typer.echo(f"feature config {cfg.key}")

    def line(r: FeatureRunResult) -> None:
        typer.echo(f"{r.status:8} {r.run_id}  frames={r.n_frames} obstacles={r.n_obstacles} "
                   f"({r.seconds:.1f} s) {r.message}")

    results = compute_features(store, cfg, runs_, force=force, on_result=line)
    skipped = skipped_features(results)
    echo_skipped(skipped)
    return skipped_status(skipped, len(results) - len(skipped))


@app.command()
def info(
    paths: Annotated[list[Path], typer.Argument(help="Bags, rosbag2 folders, or folders to search.")],
    json_out: Annotated[bool, typer.Option("--json", help="One JSON object per bag.")] = False,
) -> int:
    """Describe bags like `rosbag info`: format, storage, compression, duration, topics, health."""
    from workbench.app.info import bag_info
    from workbench.io import find_bags

    code = EXIT_OK
    objs = []
    for bag in find_bags(list(paths)):
        try:
            bi = bag_info(bag)
        except WorkbenchError as err:
            echo_err(f"FAILED   {err}")
            code = EXIT_FAILURE
            continue
        if bi.health == "damaged" and code == EXIT_OK:
            code = EXIT_DAMAGED
        s = bi.summary
        if json_out:
            objs.append({
                "path": str(s.path), "format": s.format, "storage": s.storage,
                "compression": s.compression, "size_bytes": s.size_bytes, "start_ns": s.start_ns,
                "end_ns": s.end_ns, "duration_s": bi.duration_s, "n_messages": bi.n_messages,
                "n_announced": s.n_announced, "health": bi.health, "warnings": list(bi.warnings),
                "topics": [{"topic": t.topic, "msgtype": t.msgtype, "n_messages": t.n_messages,
                            "rate_hz": t.rate_hz, "connections": t.n_connections,
                            "decodable": t.decodable, "note": t.note} for t in bi.topics],
            })
            continue
        announced = f" (announced {s.n_announced})" if s.n_announced is not None else ""
        lines = [
            f"path:        {s.path}",
            f"format:      {s.format} (storage {s.storage}, compression {s.compression})",
            f"size:        {s.size_bytes:,} bytes in {len(s.files)} file(s)",
            f"duration:    {bi.duration_s:.3f} s",
            f"messages:    {bi.n_messages}{announced}",
            f"health:      {bi.health}",
        ]
        lines += [f"  warning: {w}" for w in bi.warnings]
        lines.append("topics:")
        width = max((len(t.topic) for t in bi.topics), default=0)
        twidth = max((len(t.msgtype) for t in bi.topics), default=0)
        for t in bi.topics:
            rate = f"{t.rate_hz:8.2f} Hz" if t.rate_hz is not None else " " * 11
            note = "" if t.decodable else f"  (not decodable: {t.note})"
            conns = f"  {t.n_connections} connections" if t.n_connections > 1 else ""
            lines.append(f"  {t.topic:{width}}  {t.msgtype:{twidth}}  {t.n_messages:8d} msgs {rate}"
                         f"{conns}{note}")
        typer.echo("\n".join(lines) + "\n")
    if json_out:
        typer.echo(json.dumps(objs, indent=2))
    return code


@app.command()
def runs(
    store: StoreOpt = DEFAULT_STORE,
    json_out: Annotated[bool, typer.Option("--json", help="Print a JSON array of run objects.")] = False,
) -> int:
    """List the runs in the store."""
    from workbench.app.catalog import list_runs

    table = list_runs(store)
    typer.echo(format_table(table, "json" if json_out else "table"))
    return EXIT_OK


class OutFormat(enum.StrEnum):
    """Output formats of ``workbench query``."""

    table = "table"
    csv = "csv"
    json = "json"


class FileFormat(enum.StrEnum):
    """File formats of ``workbench export``."""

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
    """Run SQL over the store's tables (runs, topics, frames, wrench, obstacles, push_events, labels, ...).

    Read-only by default: statements that write files, attach databases, install extensions or read
    files outside the store are refused (exit 2)."""
    from workbench.app.catalog import run_query

    typer.echo(format_table(run_query(store, sql, allow_write=allow_write), fmt.value))
    return EXIT_OK


@app.command()
def export(
    table: Annotated[str, typer.Argument(help="Table name, e.g. frames.")],
    out: Annotated[Path, typer.Option("--out", help="Output file.")],
    store: StoreOpt = DEFAULT_STORE,
    fmt: Annotated[FileFormat, typer.Option("--format", help="parquet, csv or json.")]
    = FileFormat.parquet,
) -> int:
    """Write one table of the store to a file."""
    from workbench.app.catalog import export_table

    n = export_table(store, table, fmt.value, out)
    typer.echo(f"wrote {n} rows of {table} to {out}")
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
) -> int:
    """Simulate a pushing campaign in MuJoCo and write it as real bags with ground-truth sidecars."""
    from workbench.app.simulate import load_sim_config
    from workbench.app.simulate import simulate as run_simulate

    cfg = load_sim_config(config)
    paths = run_simulate(runs_, out, fmt.value, seed, cfg, jobs,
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
    from workbench.app.simulate import run_demo

    res = run_demo(runs_, out, seed=seed, jobs=jobs, fresh=fresh, on_stage=lambda s: typer.echo(f"== {s}"),
                   on_done=lambda i, p: typer.echo(f"run {i:3d}  {p}"),
                   on_result=lambda r: typer.echo(_status_line(r)))
    import pyarrow as pa

    typer.echo("\nRuns in the store:")
    typer.echo(format_table(pa.Table.from_pylist(res.summary), "table"))
    m = res.metrics
    typer.echo(f"\nModel ({m.get('split')} split, {m.get('n_train')} train / {m.get('n_test')} test frames): "
               + ", ".join(f"{k} {m[k]:.3g}" for k in ("r2", "mae", "rmse", "coverage_68", "coverage_95",
                                                       "accuracy", "f1") if isinstance(m.get(k), float)))
    coefs = m.get("coefficients", {})
    if coefs:
        typer.echo("Standardised coefficients (N per std of the feature): " + ", ".join(
            f"{name} {c['coef']:+.2f}±{c['std']:.2f}" for name, c in coefs.items() if isinstance(c, dict)
            and isinstance(c.get("coef"), float)))
        from workbench.cli.cmd_model import collinearity_note

        note = collinearity_note(coefs)
        if note:
            typer.echo(note.strip())
    typer.echo(f"Model file: {res.model}")
    typer.echo("\nStage times: " + ", ".join(f"{k} {v:.1f} s" for k, v in res.stage_s.items()))
    typer.echo(f"Store: {res.store}  (try: workbench query \"SELECT * FROM runs\" --store {res.store})")
    if res.report is not None:
        typer.echo(f"Report: open {res.report}")
    from workbench.cli.skipped import echo_skipped

    echo_skipped(res.skipped)
    if any(r.status == "failed" for r in res.ingest_results):
        return EXIT_FAILURE
    partial = res.skipped or any(r.status == "damaged" or r.warnings for r in res.ingest_results)
    return EXIT_DAMAGED if partial else EXIT_OK


def _register_commands() -> None:
    from workbench.cli import cmd_check, cmd_config, cmd_label, cmd_model, cmd_replay, cmd_report

    cmd_model.register(app)
    cmd_check.register(app)
    cmd_report.register(app)
    cmd_replay.register(app)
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
