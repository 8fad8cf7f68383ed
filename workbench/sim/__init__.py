"""sim: MuJoCo simulation of whole pushing campaigns, written as real bags."""

__all__: list[str] = []
