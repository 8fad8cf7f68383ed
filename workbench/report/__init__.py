"""report: a plain-data report context rendered to HTML and PDF.

The app builds a :class:`ReportContext` (sections of :class:`DataTable` numbers, captions and the
reasons for missing data) from the store; :func:`render_report` draws the figures in one shared
style (:mod:`workbench.report.style`) and writes ``report.html`` (self-contained, inline SVG),
``report.pdf`` (vector, numbered pages), ``figures/*.svg|png`` and ``data/*.csv``::

    files = render_report(context, Path("reports/demo"), "both")
"""

from workbench.report.context import SECTION_TITLES, Cell, DataTable, ReportContext, Section
from workbench.report.figures import ReportFigure, section_figures
from workbench.report.render import FORMATS, ReportFiles, ReportFormat, render_report
from workbench.report.style import OKABE_ITO, report_style

__all__ = [
    "FORMATS",
    "OKABE_ITO",
    "SECTION_TITLES",
    "Cell",
    "DataTable",
    "ReportContext",
    "ReportFigure",
    "ReportFiles",
    "ReportFormat",
    "Section",
    "render_report",
    "report_style",
    "section_figures",
]
