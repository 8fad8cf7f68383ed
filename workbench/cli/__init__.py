"""cli: the thin command line on top of :mod:`workbench.app`."""

from workbench.cli.main import app, main

__all__ = ["app", "main"]
