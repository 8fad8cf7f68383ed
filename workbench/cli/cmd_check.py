"""``workbench check [--repair]``: verify a store against its manifests, repair what can be recomputed.

Parameters -> :func:`~workbench.app.check.check_store` -> exit status: 0 when the store is whole (or
every problem was repaired), 1 when a problem remains.
"""

from __future__ import annotations

from typing import Annotated

from workbench.cli.cmdline import Group, Option, echo
from workbench.cli.common import DEFAULT_STORE, EXIT_FAILURE, EXIT_OK, StoreOpt, echo_err

__all__ = ["register"]


def check(
    store: StoreOpt = DEFAULT_STORE,
    repair: Annotated[bool, Option("--repair", help="Recompute damaged runs from their source bags and "
                                                    "damaged features and push events from their "
                                                    "recorded configs.")] = False,
    deep: Annotated[bool, Option("--deep", help="Read every table completely, not only its footer.")]
    = False,
) -> int:
    """Verify every run's table files and row counts against its manifest, and the label database."""
    from workbench.app.check import check_store

    report = check_store(store, repair=repair, deep=deep,
                         on_repair=lambda r: echo(f"{'repaired' if r.done else 'NOT REPAIRED':12} "
                                                  f"{r.unit}: {r.message}"))
    before = report.before
    for problem in before.problems:
        echo_err(f"problem: {problem}")
    state = "whole" if report.ok else f"{len(report.after.problems)} problem(s) remain"
    echo(f"checked {before.n_units} unit(s), {before.n_files} table file(s) in {store}: "
         f"{len(before.problems)} problem(s) found; {state}")
    if not report.ok and not repair:
        echo(f"repair with: workbench check --repair --store {store}")
    return EXIT_OK if report.ok else EXIT_FAILURE


def register(app: Group) -> None:
    """Add ``check`` to ``app``."""
    app.command("check")(check)
