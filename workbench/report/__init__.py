"""report: a plain-data report context, the sections computed into it, rendered to HTML and PDF.

The app queries the store and hands the tables to the section functions (:func:`campaign_section`,
:func:`force_section`, ..., :func:`quality_section`, which refits the model with the analysis
layer's evaluation), which return the :class:`Section` objects of a :class:`ReportContext` (sections
of :class:`DataTable` numbers, captions and the reasons for missing data); nothing here reads the
store. :func:`render_report` draws the figures in one shared style (:mod:`workbench.report.style`)
and writes ``report.html`` (self-contained, inline SVG), ``report.pdf`` (vector, numbered pages),
``figures/*.svg|png`` and ``data/*.csv``::

    files = render_report(context, Path("reports/demo"), "both")
"""

from workbench.report.claims import STUDY_FEATURES, ClaimsInputs, claims_section
from workbench.report.context import SECTION_TITLES, Cell, DataTable, ReportContext, Section, format_number
from workbench.report.dependency import DependencyInputs
from workbench.report.figures import ReportFigure, section_figures
from workbench.report.generalisation import NO_EVALUATIONS, generalisation_section
from workbench.report.quality import QualityInputs, quality_section
from workbench.report.render import FORMATS, ReportFiles, ReportFormat, render_report
from workbench.report.sections import (
    NO_FEATURES,
    NO_LABELS,
    NO_MODEL,
    NO_PUSH,
    Rows,
    campaign_section,
    dependency_section,
    empty_section,
    failed_section,
    force_section,
    running_tables,
    sample_std,
    slope_section,
    volume_section,
    vpp_section,
)
from workbench.report.skipped import SkipKey, StageOutputs, find_skipped, merge_skipped
from workbench.report.style import OKABE_ITO, report_style
from workbench.report.traces import (
    RunTrace,
    choose_band_runs,
    choose_replays,
    choose_trace_runs,
    replay_section,
    run_trace,
    traces_section,
)

__all__ = [
    "FORMATS",
    "NO_EVALUATIONS",
    "NO_FEATURES",
    "NO_LABELS",
    "NO_MODEL",
    "NO_PUSH",
    "OKABE_ITO",
    "SECTION_TITLES",
    "STUDY_FEATURES",
    "Cell",
    "ClaimsInputs",
    "DataTable",
    "DependencyInputs",
    "QualityInputs",
    "ReportContext",
    "ReportFigure",
    "ReportFiles",
    "ReportFormat",
    "Rows",
    "RunTrace",
    "Section",
    "SkipKey",
    "StageOutputs",
    "campaign_section",
    "choose_band_runs",
    "choose_replays",
    "choose_trace_runs",
    "claims_section",
    "dependency_section",
    "empty_section",
    "failed_section",
    "find_skipped",
    "force_section",
    "format_number",
    "generalisation_section",
    "merge_skipped",
    "quality_section",
    "render_report",
    "replay_section",
    "report_style",
    "run_trace",
    "running_tables",
    "sample_std",
    "section_figures",
    "slope_section",
    "traces_section",
    "volume_section",
    "vpp_section",
]
