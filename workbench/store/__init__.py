"""store: table schemas with versions, the on-disk layout, atomic run commits and DuckDB queries."""

__all__: list[str] = []
