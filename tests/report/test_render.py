"""Rendering: one self-contained HTML that a browser shows without errors, a numbered PDF, the files."""

from __future__ import annotations

import html
import itertools
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from workbench.report import SECTION_TITLES, DataTable, ReportContext, Section, render_report
from workbench.report.render import PAGE_IN

REPO = Path(__file__).resolve().parents[2]
CHROMIUM = Path("/usr/bin/chromium")


@pytest.fixture
def rendered(known_report):
    return known_report


def test_the_html_is_self_contained_with_every_section_and_figure(rendered):
    html = rendered.files.html.read_text(encoding="utf-8")
    for number, title in enumerate(SECTION_TITLES.values(), start=1):
        assert f"<h2>{number}. {title}</h2>" in html
    assert "http://" not in html.replace("http://www.w3.org", "")
    assert "https://" not in html
    assert html.count("<svg") == len(rendered.files.figures) // 2
    assert "no replay results" in html


def test_every_figure_is_written_as_svg_and_png_and_every_table_as_csv(rendered):
    svgs = [p for p in rendered.files.figures if p.suffix == ".svg"]
    assert {p.stem for p in svgs} >= {
        "campaign_runs",
        "force_by_terrain_rock",
        "coefficients",
        "feature_effects",
        "prediction_along_approach",
        "theta_by_terrain",
        "volume_by_rock",
        "force_traces",
        "quality_run",
        "quality_random",
        "vpp_classes",
    }
    assert all(p.with_suffix(".png").stat().st_size > 1000 for p in svgs)
    assert all(p.read_text(encoding="utf-8").count("\n") >= 1 for p in rendered.files.data)


def test_the_browser_shows_every_figure_without_errors_or_network(rendered):
    if not CHROMIUM.exists():
        pytest.skip("/usr/bin/chromium not present: cannot open the HTML in a browser")
    sync_api = pytest.importorskip("playwright.sync_api")
    errors: list[str] = []
    requests: list[str] = []
    out = REPO / "test-output" / "report"
    out.mkdir(parents=True, exist_ok=True)
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(
            executable_path=str(CHROMIUM),
            args=[
                "--headless=new",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
            ],
        )
        try:
            page = browser.new_page(viewport={"width": 1100, "height": 900})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("request", lambda r: requests.append(r.url) if not r.url.startswith("file:") else None)
            page.goto(rendered.files.html.as_uri())
            page.wait_for_load_state("load")
            headings = page.locator("h2").all_inner_texts()
            figures = page.locator("figure svg")
            sizes = [figures.nth(i).bounding_box() for i in range(figures.count())]
            page.screenshot(path=str(out / "report.png"), full_page=True)
            widths = {}
            for width in (1100, 700):  # a laptop window and half a screen: nothing wider than the page
                page.set_viewport_size({"width": width, "height": 900})
                page.evaluate("document.querySelectorAll('details').forEach(d => d.open = true)")
                widths[width] = page.evaluate(
                    "[document.documentElement.scrollWidth, window.innerWidth,"
                    " Math.max(...[...document.querySelectorAll('figure svg')]"
                    ".map(e => e.getBoundingClientRect().right))]"
                )
        finally:
            browser.close()
    assert errors == []
    assert requests == []
    assert headings == [f"{i}. {t}" for i, t in enumerate(SECTION_TITLES.values(), start=1)]
    assert len(sizes) == len(rendered.files.figures) // 2
    assert all(b is not None and b["width"] > 100 and b["height"] > 50 for b in sizes)
    assert (out / "report.png").stat().st_size > 10_000
    for width, (scroll, inner, right) in widths.items():
        assert scroll <= inner, f"at {width} px the page scrolls sideways ({scroll} > {inner} px)"
        assert right <= inner, f"at {width} px a figure reaches past the window ({right} > {inner} px)"


def test_the_pdf_has_a_page_per_section_and_figure_and_no_blank_page(rendered, tmp_path):
    if shutil.which("pdftoppm") is None:
        pytest.skip("pdftoppm not present: cannot convert the PDF to images")
    import numpy as np
    from matplotlib.image import imread

    n_fig = len(rendered.files.figures) // 2
    assert rendered.files.n_pages >= 1 + len(SECTION_TITLES) + n_fig  # a long section text goes on
    subprocess.run(
        ["pdftoppm", "-r", "30", "-png", str(rendered.files.pdf), str(tmp_path / "page")], check=True
    )
    pages = sorted(tmp_path.glob("page*.png"))
    assert len(pages) == rendered.files.n_pages
    for page in pages:
        img = imread(page)[..., :3]
        assert float(np.mean(img < 0.9)) > 0.002, f"{page.name} is blank"


def test_a_context_renders_without_any_store(tmp_path):
    table = DataTable(
        "label_coverage", ("status", "n_runs"), (("labelled", 1), ("unlabelled", 0), ("invalid", 0))
    )
    runs = DataTable(
        "runs_by_terrain_rock", ("terrain", "rock", "n_runs", "n_frames"), (("flat", "r1", 1, 3),)
    )
    sections = (
        Section("campaign", "1 run.", (runs, table)),
        *(Section(k, "nothing", missing="no data") for k in list(SECTION_TITLES)[1:]),
    )
    ctx = ReportContext("t", "s", "all runs", 1, 3, "now", 20.0, sections)
    files = render_report(ctx, tmp_path / "out", "html")
    assert files.pdf is None
    assert (tmp_path / "out/data/campaign__label_coverage.csv").read_text() == (
        "status,n_runs\nlabelled,1\nunlabelled,0\ninvalid,0\n"
    )


def test_csv_cells_keep_full_float_precision_and_blank_missing_values():
    t = DataTable("x", ("a", "b"), ((0.1 + 0.2, None), (float("nan"), 2)))
    assert t.to_csv() == "a,b\n0.30000000000000004,\n,2\n"


def media_boxes(pdf: Path) -> list[tuple[float, ...]]:
    """Each page's MediaBox, read from the PDF's bytes (matplotlib writes page objects uncompressed)."""
    found = re.findall(rb"/MediaBox\s*\[\s*([-\d.\s]+?)\s*\]", pdf.read_bytes())
    return [tuple(float(v) for v in box.split()) for box in found]


def test_every_pdf_page_has_the_same_size_a4_landscape(rendered):
    boxes = media_boxes(rendered.files.pdf)
    assert len(boxes) == rendered.files.n_pages
    assert set(boxes) == {(0.0, 0.0, round(PAGE_IN[0] * 72, 2), round(PAGE_IN[1] * 72, 2))}


def pdf_words(pdf: Path) -> list[tuple[float, float, list[tuple[float, float, float, float, str]]]]:
    """Per page: its width and height (pt) and its words with their boxes, from ``pdftotext -bbox``."""
    args = ["pdftotext", "-bbox", str(pdf), "-"]
    out = subprocess.run(args, capture_output=True, text=True, check=True).stdout
    pages = []
    for w, h, body in re.findall(r'<page width="([\d.]+)" height="([\d.]+)">(.*?)</page>', out, re.S):
        words = [(float(a), float(b), float(c), float(d), html.unescape(t)) for a, b, c, d, t in re.findall(
            r'<word xMin="([\d.]+)" yMin="([\d.]+)" xMax="([\d.]+)" yMax="([\d.]+)">(.*?)</word>', body)]
        pages.append((float(w), float(h), words))
    return pages


def test_no_two_words_of_a_pdf_page_overlap_and_each_section_heading_stands_alone(rendered):
    if shutil.which("pdftotext") is None:
        pytest.skip("pdftotext not present: cannot read the words of the PDF")
    pages = pdf_words(rendered.files.pdf)
    headings = {f"{i}. {t}" for i, t in enumerate(SECTION_TITLES.values(), start=1)}
    problems = []
    for n, (w, h, words) in enumerate(pages, start=1):
        for a, b in itertools.combinations(words, 2):
            if a[0] < b[2] - 0.5 and b[0] < a[2] - 0.5 and a[1] < b[3] - 0.5 and b[1] < a[3] - 0.5:
                problems.append(f"page {n}: {a[4]!r} overlaps {b[4]!r}")
        problems += [f"page {n}: {x[4]!r} is off the page" for x in words
                     if x[0] < 0 or x[1] < 0 or x[2] > w or x[3] > h]
        top = min(words, key=lambda x: x[1])
        line = [x for x in words if x[1] < top[3]]  # the words beside the topmost one
        rest = [x for x in words if x not in line]
        head = " ".join(x[4] for x in sorted(line))
        if head.removesuffix(" (continued)") in headings:
            problems += [f"page {n}: {x[4]!r} reaches into the heading {head!r}" for x in rest
                         if x[1] < max(y[3] for y in line)]
    assert problems == []
    tops = [" ".join(x[4] for x in sorted(words) if x[1] < min(words, key=lambda y: y[1])[3])
            for _, _, words in pages]
    assert sum(t in headings for t in tops) >= len(SECTION_TITLES)  # every section's pages start so


NUMBER = re.compile(r"(?<![\w.])-?\d+\.\d+(?![\w.])")


def long_numbers(text: str, digits: int = 6) -> list[str]:
    """The decimal numbers in ``text`` with more than ``digits`` significant digits."""
    return [n for n in NUMBER.findall(text) if len(n.lstrip("-").replace(".", "").lstrip("0")) > digits]


def test_no_number_a_reader_sees_has_more_than_six_significant_digits(rendered):
    page = rendered.files.html.read_text(encoding="utf-8")
    visible = re.sub(r"<(svg|style)\b.*?</\1>", " ", page, flags=re.S)
    visible = html.unescape(re.sub(r"<[^>]+>", " ", visible))
    assert "Intercept" in visible
    assert long_numbers(visible) == []
    if shutil.which("pdftotext") is not None:
        text = subprocess.run(["pdftotext", str(rendered.files.pdf), "-"], capture_output=True, text=True,
                              check=True).stdout
        assert long_numbers(text) == []


def test_long_numbers_finds_what_a_reader_should_not_see():
    assert long_numbers("Intercept -16.369393468795522 N, delta 20 N, V 0.0001234 m3, 0.1.0") == [
        "-16.369393468795522"]
