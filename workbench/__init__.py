"""Rock Pushability Workbench: offline ingestion, perception features and pushability models.

Layers (each imports only from the layers below it)::

    cli -> app -> report | label | replay | sim -> twin -> analysis
        -> store -> features -> decode -> io -> core
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
