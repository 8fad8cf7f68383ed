"""A progress listener for tests: what each finished item was (:mod:`workbench.core.progress`)."""

from __future__ import annotations

__all__ = ["Heard"]


class Heard:
    """Keeps ``advance``'s item descriptions (e.g. ``"<bag> part 2"``, ``"<run> frames 0-4"``) in order."""

    def __init__(self) -> None:
        self.items: list[str] = []

    def begin(self, what: str, total: int | None) -> None:
        del what, total

    def advance(self, item: str) -> None:
        self.items.append(item)

    def end(self) -> None:
        pass
