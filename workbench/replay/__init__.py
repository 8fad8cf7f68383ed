"""replay: logged pushes replayed against a MuJoCo twin built from the log."""

__all__: list[str] = []
