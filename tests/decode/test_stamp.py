"""resolve_stamp: the header stamp when the writer set one, the log time otherwise."""

from __future__ import annotations

from workbench.decode import resolve_stamp, stamp_to_ns


def test_a_set_header_stamp_is_used() -> None:
    assert resolve_stamp(1_700_000_000_123_456_789, 1_700_000_000_200_000_000) == (
        1_700_000_000_123_456_789,
        "header",
    )


def test_a_zero_header_stamp_falls_back_to_the_log_time() -> None:
    assert resolve_stamp(0, 1_700_000_000_200_000_000) == (1_700_000_000_200_000_000, "log")


def test_a_negative_header_stamp_is_treated_as_unset() -> None:
    assert resolve_stamp(-5, 42) == (42, "log")


def test_stamps_are_integer_nanoseconds() -> None:
    assert stamp_to_ns(1_439_215_173, 917_181_807) == 1_439_215_173_917_181_807
