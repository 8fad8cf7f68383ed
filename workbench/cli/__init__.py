"""cli: the thin command line on top of :mod:`workbench.app`."""

__all__: list[str] = []
