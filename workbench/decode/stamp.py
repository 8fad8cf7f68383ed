"""Which clock a record's time comes from: the header stamp, or the bag's log time."""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt

from workbench.decode.records import TimeSource

__all__ = ["TimeSourceChoice", "choose_stamp", "choose_stamps", "resolve_stamp", "stamp_to_ns"]

TimeSourceChoice = Literal["auto", "header", "log"]
"""Which clock to take: ``header``, ``log``, or ``auto`` (the header stamp unless it is unset)."""


def stamp_to_ns(sec: int, nanosec: int) -> int:
    """A ROS time (seconds + nanoseconds) as integer nanoseconds."""
    return int(sec) * 1_000_000_000 + int(nanosec)


def resolve_stamp(header_stamp_ns: int, log_time_ns: int) -> tuple[int, TimeSource]:
    """The time to use for a message: its header stamp, or the log time when the stamp is unset.

    Real bags have both: drivers that fill the header, and hand-built messages with a zero stamp.
    A zero (or negative, which no clock writes) stamp means unset.
    """
    if header_stamp_ns > 0:
        return int(header_stamp_ns), "header"
    return int(log_time_ns), "log"


def choose_stamp(choice: TimeSourceChoice, header_stamp_ns: int, log_time_ns: int) -> tuple[int, TimeSource]:
    """The time of one message under ``choice`` (``auto``: :func:`resolve_stamp`) and its source."""
    if choice == "header":
        return header_stamp_ns, "header"
    if choice == "log":
        return log_time_ns, "log"
    return resolve_stamp(header_stamp_ns, log_time_ns)


def choose_stamps(choice: TimeSourceChoice, header_stamp_ns: npt.NDArray[np.int64],
                  log_time_ns: npt.NDArray[np.int64]) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.bool_]]:
    """:func:`choose_stamp` for arrays of messages: the times (n,) and whether each is the log time."""
    n = len(log_time_ns)
    if choice == "header":
        use_log = np.zeros(n, np.bool_)
    elif choice == "log":
        use_log = np.ones(n, np.bool_)
    else:
        use_log = header_stamp_ns <= 0
    return np.where(use_log, log_time_ns, header_stamp_ns), use_log
