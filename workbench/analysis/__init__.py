"""analysis: datasets from the store, models, evaluation and model files."""

__all__: list[str] = []
