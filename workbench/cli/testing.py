"""Run a command in this process and capture what it prints (for tests), like click's ``CliRunner``."""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass
from typing import TYPE_CHECKING

from workbench.cli.cmdline import CommandLineError, Exit

if TYPE_CHECKING:
    from collections.abc import Sequence

    from workbench.cli.cmdline import Group

__all__ = ["CliRunner", "Result"]


@dataclass(frozen=True)
class Result:
    """What a command printed, its exit status and the exception it raised (None if it returned)."""

    exit_code: int
    stdout: str
    stderr: str
    output: str  # stdout and stderr interleaved, as a terminal shows them
    exception: BaseException | None
    return_value: object = None  # what the command function returned (its exit status)


class _Tee(io.StringIO):
    def __init__(self, both: io.StringIO) -> None:
        super().__init__()
        self.both = both

    def write(self, s: str) -> int:
        self.both.write(s)
        return super().write(s)


class CliRunner:
    """``CliRunner().invoke(app, ["ingest", ...])``: the command's :class:`Result`."""

    def invoke(self, app: Group, args: Sequence[str], standalone_mode: bool = True,
               catch_exceptions: bool = True) -> Result:
        """Run ``app`` with ``args``. A usage error is exit status 2 (with its message on stderr) and
        an :class:`~workbench.cli.cmdline.Exit` its code; with ``standalone_mode=False`` the usage
        error is also the result's exception. Any other exception is the result's exception (exit 1),
        or raised with ``catch_exceptions=False``."""
        both = io.StringIO()
        out, err = _Tee(both), _Tee(both)
        exception: BaseException | None = None
        rv: object = None
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rv = app.run(list(args), prog=app.name or "workbench")
                code = rv if isinstance(rv, int) else 0
            except Exit as exc:
                code = exc.exit_code
            except CommandLineError as exc:
                exc.show()
                code, exception = exc.exit_code, None if standalone_mode else exc
            except Exception as exc:
                if not catch_exceptions:
                    raise
                code, exception = 1, exc
        return Result(code, out.getvalue(), err.getvalue(), both.getvalue(), exception, rv)
