"""Which clock a record's time comes from: the header stamp, or the bag's log time."""

from __future__ import annotations

from workbench.decode.records import TimeSource

__all__ = ["resolve_stamp", "stamp_to_ns"]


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
