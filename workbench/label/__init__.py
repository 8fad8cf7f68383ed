"""label: run labels as append-only events, from the command line and a local web page."""

__all__: list[str] = []
