"""Rendering: one self-contained HTML that a browser shows without errors, a numbered PDF, the files."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
from knownstore import make_known_store

from workbench.app.model import fit_model
from workbench.app.report import make_report
from workbench.report import SECTION_TITLES, DataTable, ReportContext, Section, render_report

REPO = Path(__file__).resolve().parents[2]
CHROMIUM = Path("/usr/bin/chromium")


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory):
    tmp = tmp_path_factory.mktemp("render")
    root = make_known_store(tmp / "known")
    fit_model(root, out=tmp / "model.pkl")
    return make_report(root, tmp / "out", model_path=tmp / "model.pkl", fmt="both")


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
        "dependency_graph",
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
        finally:
            browser.close()
    assert errors == []
    assert requests == []
    assert headings == [f"{i}. {t}" for i, t in enumerate(SECTION_TITLES.values(), start=1)]
    assert len(sizes) == len(rendered.files.figures) // 2
    assert all(b is not None and b["width"] > 100 and b["height"] > 50 for b in sizes)
    assert (out / "report.png").stat().st_size > 10_000


def test_the_pdf_has_a_page_per_section_and_figure_and_no_blank_page(rendered, tmp_path):
    if shutil.which("pdftoppm") is None:
        pytest.skip("pdftoppm not present: cannot convert the PDF to images")
    import numpy as np
    from matplotlib.image import imread

    n_fig = len(rendered.files.figures) // 2
    assert rendered.files.n_pages == 1 + len(SECTION_TITLES) + n_fig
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
