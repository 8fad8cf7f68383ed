"""report: a plain-data report context rendered to HTML and PDF."""

__all__: list[str] = []
