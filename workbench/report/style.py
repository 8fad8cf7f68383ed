"""The one figure style of every report: Okabe-Ito colours, readable sizes, vector-friendly text."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, Final

__all__ = ["NEGATIVE", "OKABE_ITO", "POSITIVE", "RC_PARAMS", "colour", "report_style"]

OKABE_ITO: Final[tuple[str, ...]] = (
    "#0072B2",  # blue
    "#E69F00",  # orange
    "#009E73",  # bluish green
    "#CC79A7",  # reddish purple
    "#56B4E9",  # sky blue
    "#D55E00",  # vermillion
    "#F0E442",  # yellow
    "#000000",  # black
)
"""Okabe & Ito's colour-blind-safe palette (yellow late: it is weak on white)."""

POSITIVE: Final = "#0072B2"
"""Colour of a positive coefficient (blue)."""
NEGATIVE: Final = "#D55E00"
"""Colour of a negative coefficient (vermillion)."""

RC_PARAMS: Final[dict[str, Any]] = {
    "font.size": 10.0,
    "axes.titlesize": 11.0,
    "axes.labelsize": 10.0,
    "xtick.labelsize": 9.0,
    "ytick.labelsize": 9.0,
    "legend.fontsize": 9.0,
    "figure.titlesize": 12.0,
    "axes.prop_cycle": None,  # set in report_style (a cycler)
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.6,
    "figure.dpi": 100.0,
    "savefig.dpi": 110.0,
    "svg.fonttype": "none",
    "pdf.fonttype": 42,
    "svg.hashsalt": "workbench-report",
    "figure.constrained_layout.use": True,
}
"""Matplotlib settings of the report figures."""


def colour(i: int) -> str:
    """The ``i``-th palette colour (cycling)."""
    return OKABE_ITO[i % len(OKABE_ITO)]


@contextmanager
def report_style() -> Iterator[None]:
    """Apply :data:`RC_PARAMS` for the duration of the block."""
    import matplotlib as mpl
    from cycler import cycler

    params: Any = dict(RC_PARAMS)
    params["axes.prop_cycle"] = cycler(color=list(OKABE_ITO))
    with mpl.rc_context(params):
        yield
