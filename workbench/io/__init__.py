"""io: open a bag of any format, list its connections, iterate raw messages in time order.

The format is sniffed from magic bytes, never from the suffix.
"""

from workbench.io.types import BagFormat, BagSummary, Connection, Health, RawMessage

__all__ = ["BagFormat", "BagSummary", "Connection", "Health", "RawMessage"]
