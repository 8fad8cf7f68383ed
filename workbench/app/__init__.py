"""app: use cases (ingest, info, query, export, ...) that orchestrate the layers below."""

__all__: list[str] = []
