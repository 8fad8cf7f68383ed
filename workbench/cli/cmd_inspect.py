"""``workbench cat BAG [--topic T]... [--limit N] [--full]``: a bag's messages, decoded, as JSON lines.

Parameters -> :func:`~workbench.app.cat.cat_bag` -> one JSON object per message on standard output
(``{"topic", "log_time_ns", "msgtype", "message"}``, like ``mcap cat --json``), warnings on standard
error -> exit status (0; 3 when the bag is damaged; 1 when nothing chosen could be decoded; 2 for an
unknown topic). A closed pipe (``| head``) ends the command quietly.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

from workbench.cli.cmdline import Argument, Group, Option
from workbench.cli.common import EXIT_OK, echo_err, exit_status

if TYPE_CHECKING:
    from workbench.app.cat import CatRecord

__all__ = ["register"]


def _print_record(record: CatRecord) -> None:
    sys.stdout.write(json.dumps(record.as_dict(), allow_nan=False) + "\n")


def _quiet_stdout() -> None:
    """After a reader closed the pipe: send what is left to /dev/null so the exit flush cannot fail."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def cat(
    bag: Annotated[Path, Argument(help="A bag file, rosbag2 folder or MCAP file.")],
    topics: Annotated[list[str] | None, Option("--topic", help="Topic to print (repeatable; "
                                               "none: every topic).")] = None,
    limit: Annotated[int | None, Option("--limit", min=0, help="Print at most N messages in all.")]
    = None,
    full: Annotated[bool, Option("--full", help="Print byte arrays and long arrays in full (else "
                                                "a length and their first values).")] = False,
) -> int:
    """Print a bag's messages, decoded, as JSON lines in log-time order (like `mcap cat --json`)."""
    from workbench.app.cat import cat_bag

    try:
        result = cat_bag(bag, topics or (), limit=limit, full=full, on_message=_print_record,
                         on_warning=lambda text: echo_err(f"warning: {text}"))
        sys.stdout.flush()
    except BrokenPipeError:
        _quiet_stdout()
        return EXIT_OK
    return exit_status(result.outcome)


def register(app: Group) -> None:
    """Add ``cat`` to ``app``."""
    app.command("cat")(cat)
