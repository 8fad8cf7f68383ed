"""Render a :class:`ReportContext`: figure files, CSV files, one self-contained HTML file and a PDF.

Layout of ``out``::

    report.html            figures inline as SVG, no external URL
    report.pdf             vector, numbered A4-landscape pages: a cover, each section's text (more
                           pages when it runs long) and each figure below its section's heading
    figures/<name>.svg     every figure, also as .png
    data/<section>__<table>.csv   the numbers behind every figure and table
    data/skipped_runs.csv  the runs a stage left out because it failed on them (when there are any)
"""

from __future__ import annotations

import io
import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Final, Literal

from workbench.core.errors import ReportError
from workbench.core.progress import task
from workbench.report.context import DataTable, ReportContext, Section, format_number
from workbench.report.figures import ReportFigure, section_figures
from workbench.report.style import report_style

if TYPE_CHECKING:
    from matplotlib.figure import Figure
    from matplotlib.transforms import Bbox

__all__ = [
    "FIGURE_ROOM_IN", "FORMATS", "PAGE_IN", "ReportFiles", "ReportFormat", "render_report", "write_png",
]

ReportFormat = Literal["html", "pdf", "both"]
FORMATS: Final[tuple[str, ...]] = ("html", "pdf", "both")
_HTML_ROWS: Final = 40  # tables longer than this are shown in part (the CSV holds all rows)


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`render_report` wrote."""

    out_dir: Path
    html: Path | None
    pdf: Path | None
    figures: tuple[Path, ...]
    data: tuple[Path, ...]
    n_pages: int

    @property
    def main(self) -> Path:
        """The file to open: the HTML when written, else the PDF."""
        main = self.html or self.pdf
        if main is None:  # pragma: no cover - render_report always writes one
            raise ReportError("the report wrote neither HTML nor PDF")
        return main


def _svg_text(fig: ReportFigure) -> str:
    buf = io.StringIO()
    fig.figure.savefig(buf, format="svg", metadata={"Date": None})
    # the RDF metadata block only names namespaces (dc, cc): drop it, so no URL but w3.org's remains
    text = re.sub(r"<metadata>.*?</metadata>\s*", "", buf.getvalue(), flags=re.DOTALL)
    start = text.find("<svg")
    svg = text[start:] if start >= 0 else text
    # a fixed size in pt scales badly in a page: keep the aspect ratio, let CSS set the width
    return re.sub(r'<svg([^>]*?)\swidth="[^"]*"\sheight="[^"]*"', r'<svg\1 class="figure"', svg, count=1)


def write_png(figure: Figure, path: Path) -> None:
    """``figure`` as the report's PNG file (the report style's resolution, no timestamp)."""
    with report_style():
        figure.savefig(path, format="png", metadata={"Software": "workbench report"})


def _cell_html(v: object) -> str:
    from html import escape

    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, float):
        return f"{v:.4g}"
    return escape(str(v))


def _table_html(table: DataTable, csv_name: str) -> str:
    from html import escape

    head = "".join(f"<th>{escape(c)}</th>" for c in table.columns)
    body = "".join(
        "<tr>" + "".join(f"<td>{_cell_html(v)}</td>" for v in row) + "</tr>"
        for row in table.rows[:_HTML_ROWS]
    )
    more = (
        f'<p class="more">{table.n_rows - _HTML_ROWS} more rows in data/{escape(csv_name)}</p>'
        if table.n_rows > _HTML_ROWS
        else ""
    )
    return (
        f"<details><summary>Table {escape(table.name)} ({table.n_rows} rows; data/{escape(csv_name)})"
        f'</summary><div class="scroll"><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'
        f"</div>{more}</details>"
    )


_TEMPLATE: Final = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{{ ctx.title }}</title>
<style>
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif; font-size: 16px;
       line-height: 1.5; color: #111; max-width: 1000px; margin: 0 auto; padding: 1rem 1.5rem; }
h1 { font-size: 1.7rem; } h2 { font-size: 1.3rem; border-bottom: 1px solid #ccc; margin-top: 2.2rem; }
.caption { color: #333; } .missing { background: #FFF4E0; border-left: 4px solid #E69F00; padding: .5rem
        1rem; }
figure { margin: 1rem 0; } svg.figure { width: 100%; height: auto; display: block; }
figcaption { font-size: .9rem; color: #444; }
table { border-collapse: collapse; font-size: .85rem; margin: .5rem 0; }
th, td { border: 1px solid #ddd; padding: 2px 6px; text-align: right; } th { background: #f3f3f3; }
nav ol { columns: 2; } .meta { color: #555; font-size: .9rem; } .scroll { overflow-x: auto; }
</style></head>
<body>
<h1>{{ ctx.title }}</h1>
<p class="meta">Store <b>{{ ctx.store_name }}</b> · {{ ctx.selection }} · {{ ctx.n_runs }} runs,
{{ ctx.n_frames }} frames · force limit δ = {{ "%g"|format(ctx.delta_n) }} N · generated
{{ ctx.generated }}</p>
{% if ctx.provenance %}<p class="meta">{% for k, v in ctx.provenance.items() %}{{ k }}: {{ v }}
{% if not loop.last %} · {% endif %}{% endfor %}</p>{% endif %}
{% if ctx.skipped %}<div class="missing" id="skipped"><b>{{ ctx.skipped|length }} run(s) left out because
a stage failed on them</b> (data/skipped_runs.csv):<ul>{% for run, stage, reason in ctx.skipped %}
<li><code>{{ run }}</code> ({{ stage }}): {{ reason }}</li>{% endfor %}</ul></div>{% endif %}
<nav><ol>{% for s in sections %}<li><a href="#{{ s.section.key }}">{{ s.section.title }}</a></li>
{% endfor %}</ol></nav>
{% for s in sections %}
<section id="{{ s.section.key }}">
<h2>{{ s.section.number }}. {{ s.section.title }}</h2>
<p class="caption">{{ s.section.caption }}</p>
{% if s.section.missing %}<p class="missing">{{ s.section.missing }}</p>{% endif %}
{% for n in s.section.notes %}<p class="caption">{{ n }}</p>{% endfor %}
{% for f in s.figures %}<figure id="fig-{{ f.name }}">{{ f.svg|safe }}<figcaption>Figure {{ f.number }}:
        {{ f.title }}
(figures/{{ f.name }}.svg)</figcaption></figure>{% endfor %}
{% for t in s.tables %}{{ t|safe }}{% endfor %}
</section>
{% endfor %}
</body></html>
"""


@dataclass(frozen=True)
class _HtmlFigure:
    name: str
    title: str
    number: int
    svg: str


@dataclass(frozen=True)
class _HtmlSection:
    section: Section
    figures: tuple[_HtmlFigure, ...]
    tables: tuple[str, ...]


def _csv_name(section: Section, table: DataTable) -> str:
    return f"{section.key}__{table.name}.csv"


PAGE_IN: Final = (11.69, 8.27)
"""The size of every PDF page (inches): A4 landscape."""
_MARGIN_IN: Final = 0.4
_HEADER_IN: Final = 0.45  # the band above a figure that holds its section heading
_LINE_IN: Final = 0.19  # text pages: one line of 10 pt text
_GAP_IN: Final = 0.07  # ... and the gap after a paragraph
_WRAP: Final = 140  # characters per line on a text page
_MAX_ENLARGE: Final = 1.25  # a small figure grows on its page (its text does not), up to this much
FIGURE_ROOM_IN: Final = (PAGE_IN[0] - 2 * _MARGIN_IN, PAGE_IN[1] - 2 * _MARGIN_IN - _HEADER_IN)
"""The room a figure has on its PDF page (inches); a larger one is shrunk, which crowds its text."""


def _text_pages(title: str, lines: Sequence[str]) -> list[tuple[str, list[list[str]]]]:
    """``lines`` wrapped and cut into pages of :data:`PAGE_IN`: ``(page title, paragraphs)`` each;
    the pages after the first are titled ``(continued)``; nothing is cut off."""
    import textwrap

    room = PAGE_IN[1] - 2 * _MARGIN_IN - 0.5  # below the title
    pages: list[tuple[str, list[list[str]]]] = [(title, [])]
    used = 0.0
    for line in lines:
        parts = textwrap.wrap(line, _WRAP, subsequent_indent="   " if line.startswith("   ") else "") or [""]
        while parts:
            fit = max(int((room - used - _GAP_IN) // _LINE_IN), 0)
            if fit == 0 or (fit < len(parts) and fit < 3 and pages[-1][1]):
                pages.append((f"{title} (continued)", []))
                used = 0.0
                continue
            chunk, parts = parts[:fit], parts[fit:]
            pages[-1][1].append(chunk)
            used += len(chunk) * _LINE_IN + _GAP_IN
    return pages


def _text_page(title: str, paragraphs: Sequence[Sequence[str]]) -> _Page:
    from matplotlib.figure import Figure

    fig = Figure(figsize=PAGE_IN)
    inch = fig.dpi_scale_trans
    x, y = _MARGIN_IN + 0.2, PAGE_IN[1] - _MARGIN_IN
    fig.text(x, y, title, fontsize=16, weight="bold", va="top", transform=inch)
    y -= 0.5
    for para in paragraphs:
        for part in para:
            fig.text(x, y, part, fontsize=10, va="top", transform=inch)
            y -= _LINE_IN
        y -= _GAP_IN
    return _Page(fig)


def render_report(ctx: ReportContext, out_dir: Path, fmt: ReportFormat = "both") -> ReportFiles:
    """Write the report of ``ctx`` under ``out_dir`` (created): figures, CSVs and the format(s) asked."""
    if fmt not in FORMATS:
        raise ReportError(f"report format must be one of {', '.join(FORMATS)}; got {fmt!r}")
    out_dir = Path(out_dir)
    fig_dir, data_dir = out_dir / "figures", out_dir / "data"
    try:
        fig_dir.mkdir(parents=True, exist_ok=True)
        data_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ReportError(f"cannot create the report folder {out_dir} ({err.strerror})") from err
    data_files: list[Path] = []
    fig_files: list[Path] = []
    html_sections: list[_HtmlSection] = []
    pdf_pages: list[tuple[Section, ReportFigure | None]] = []
    number = 0
    if ctx.skipped:
        path = data_dir / "skipped_runs.csv"
        path.write_text(ctx.skipped_table().to_csv(), encoding="utf-8")
        data_files.append(path)
    n_steps = len(ctx.sections) + (fmt in ("html", "both")) + (fmt in ("pdf", "both"))
    with report_style(), task("render", n_steps) as advance:
        for section in ctx.sections:
            t0 = time.perf_counter()
            tables_html = []
            for table in section.tables:
                path = data_dir / _csv_name(section, table)
                path.write_text(table.to_csv(), encoding="utf-8")
                data_files.append(path)
                tables_html.append(_table_html(table, path.name))
            try:
                figures = section_figures(section)
            except (ValueError, LookupError, TypeError, ArithmeticError, ReportError) as err:
                # a rendering bug (or one run's odd numbers) must not lose the report: the section
                # keeps its text and tables and says why its figures are missing
                figures = []
                why = f"The figures of this section could not be drawn ({type(err).__name__}: {err})."
                section = replace(section, notes=(*section.notes, why))
            html_figs = []
            pdf_pages.append((section, None))
            for fig in figures:
                number += 1
                svg = fig_dir / f"{fig.name}.svg"
                png = fig_dir / f"{fig.name}.png"
                text = _svg_text(fig)
                svg.write_text(text, encoding="utf-8")
                write_png(fig.figure, png)
                fig_files += [svg, png]
                html_figs.append(_HtmlFigure(fig.name, fig.title, number, text))
                pdf_pages.append((section, fig))
            html_sections.append(_HtmlSection(section, tuple(html_figs), tuple(tables_html)))
            advance(f"{section.number}. {section.title}: {len(figures)} figure(s) "
                    f"({time.perf_counter() - t0:.1f} s)")
        html_path = pdf_path = None
        n_pages = 0
        if fmt in ("html", "both"):
            t0 = time.perf_counter()
            html_path = _write_html(ctx, html_sections, out_dir)
            advance(f"{html_path.name} ({time.perf_counter() - t0:.1f} s)")
        if fmt in ("pdf", "both"):
            t0 = time.perf_counter()
            pdf_path, n_pages = _write_pdf(ctx, pdf_pages, out_dir)
            advance(f"{pdf_path.name}: {n_pages} pages ({time.perf_counter() - t0:.1f} s)")
    return ReportFiles(out_dir, html_path, pdf_path, tuple(fig_files), tuple(data_files), n_pages)


def _write_html(ctx: ReportContext, sections: list[_HtmlSection], out_dir: Path) -> Path:
    import jinja2

    env = jinja2.Environment(autoescape=True, undefined=jinja2.StrictUndefined)
    text = env.from_string(_TEMPLATE).render(ctx=ctx, sections=sections)
    path = out_dir / "report.html"
    path.write_text(text, encoding="utf-8")
    return path


def _write_pdf(
    ctx: ReportContext, figure_pages: list[tuple[Section, ReportFigure | None]], out_dir: Path
) -> tuple[Path, int]:
    """One page of :data:`PAGE_IN` per cover, section text (more when it runs long) and figure."""
    import functools

    from matplotlib.backends.backend_pdf import PdfPages

    path = out_dir / "report.pdf"
    cover = [
        f"Store: {ctx.store_name}",
        f"Selection: {ctx.selection}",
        f"{ctx.n_runs} runs, {ctx.n_frames} frames; force limit delta = {format_number(ctx.delta_n)} N",
        f"Generated: {ctx.generated}",
    ]
    cover += [f"{k}: {v}" for k, v in ctx.provenance.items()]
    if ctx.skipped:
        cover += ["", f"{len(ctx.skipped)} run(s) left out because a stage failed on them:"]
        cover += [f"  {run} ({stage}): {reason}" for run, stage, reason in ctx.skipped[:20]]
        if len(ctx.skipped) > 20:
            cover.append(f"  ... and {len(ctx.skipped) - 20} more in data/skipped_runs.csv")
    cover += [""] + [
        f"{s.number}. {s.title}" + (f" - {s.missing}" if s.missing else "") for s in ctx.sections
    ]
    makers: list[Callable[[], _Page]] = [
        functools.partial(_text_page, title, paras) for title, paras in _text_pages(ctx.title, cover)
    ]
    for section, fig in figure_pages:
        heading = f"{section.number}. {section.title}"
        if fig is None:
            makers += [functools.partial(_text_page, title, paras)
                       for title, paras in _text_pages(heading, _section_lines(section))]
        else:
            makers.append(functools.partial(_figure_page, fig.figure, heading))
    with PdfPages(path, metadata={"Title": ctx.title, "Creator": "workbench report"}) as pdf:
        for n, make in enumerate(makers, start=1):
            page = make()
            x0, y0 = page.origin_in
            mark = page.figure.text(*_fraction(page.figure, x0 + PAGE_IN[0] / 2, y0 + 0.15),
                                    f"page {n} of {len(makers)}", ha="center", va="bottom", fontsize=8,
                                    color="#444444")
            try:
                pdf.savefig(page.figure, bbox_inches=page.box())
            finally:
                mark.remove()
                page.restore()
    return path, len(makers)


def _keep() -> None:
    """Nothing to put back."""


@dataclass(frozen=True)
class _Page:
    """A PDF page: the figure drawn on it, where the page's lower left corner is in the figure's
    inches (the page may reach beyond the figure) and what puts the figure back afterwards."""

    figure: Figure
    origin_in: tuple[float, float] = (0.0, 0.0)
    restore: Callable[[], None] = _keep

    def box(self) -> Bbox:
        """The page in the figure's inches: what is saved."""
        from matplotlib.transforms import Bbox

        x0, y0 = self.origin_in
        return Bbox([[x0, y0], [x0 + PAGE_IN[0], y0 + PAGE_IN[1]]])


def _fraction(fig: Figure, x_in: float, y_in: float) -> tuple[float, float]:
    """A point given in the figure's inches as a fraction of the figure (what ``fig.text`` takes;
    unlike inches, fractions follow the figure when ``savefig`` saves a box around it)."""
    w, h = (float(v) for v in fig.get_size_inches())
    return x_in / w, y_in / h


def _figure_page(fig: Figure, heading: str) -> _Page:
    """``fig`` on a page of :data:`PAGE_IN` (scaled to fit, never stretched), centred across, right
    below a band that holds the section ``heading``: the heading lies outside the figure, so it
    overlaps nothing of it."""
    w, h = (float(v) for v in fig.get_size_inches())
    room_w, room_h = FIGURE_ROOM_IN
    scale = min(_MAX_ENLARGE, room_w / w, room_h / h)
    if scale != 1.0:
        fig.set_size_inches(w * scale, h * scale)
    fw, fh = (float(v) for v in fig.get_size_inches())
    x0 = -(PAGE_IN[0] - fw) / 2
    y0 = fh + _MARGIN_IN + _HEADER_IN - PAGE_IN[1]
    head = fig.text(*_fraction(fig, x0 + _MARGIN_IN + 0.2, fh + _HEADER_IN / 2), heading, ha="left",
                    va="center", fontsize=11, weight="bold", color="#444444")
    # Saving a box larger than the figure makes that box the figure's bbox while it is drawn, and a
    # figure legend placed outside the axes is anchored to the figure's bbox (it would sit at the
    # page's edge): so the layout is done here, at the figure's size on the page, and frozen, with
    # such legends anchored to the figure itself.
    engine = fig.get_layout_engine()
    fig.draw_without_rendering()
    fig.set_layout_engine("none")
    loose = [leg for leg in fig.legends if leg.get_bbox_to_anchor() is fig.bbox]
    for leg in loose:
        leg.set_bbox_to_anchor((0.0, 0.0, 1.0, 1.0), transform=fig.transFigure)

    def restore() -> None:
        for leg in loose:
            leg.set_bbox_to_anchor(None)
        fig.set_layout_engine(engine if engine is not None else "none")
        head.remove()
        fig.set_size_inches(w, h)

    return _Page(fig, (x0, y0), restore)


def _section_lines(section: Section) -> list[str]:
    """The text page of a section: caption, why data is missing, notes, and its small tables."""
    lines = [section.caption]
    if section.missing:
        lines.append(f"Missing: {section.missing}")
    lines += list(section.notes)
    for table in section.tables:
        if table.n_rows > 12 or len(table.columns) > 9:
            lines.append(f"Table {table.name}: {table.n_rows} rows in data/{_csv_name(section, table)}")
            continue
        lines.append(f"Table {table.name} (data/{_csv_name(section, table)}):")
        lines.append("   " + " | ".join(table.columns))
        lines += ["   " + " | ".join(_cell_text(v) for v in row) for row in table.rows]
    return lines


def _cell_text(v: object) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)
