"""Every report figure reads cleanly: measured on the drawn figure, in display coordinates, with the
text and legend bounding boxes matplotlib computes (issue 15: overlapping tick labels, legends over
the data, a section title over a figure title).

The figures are those of a demo-sized context (``demolike.py``: 18 terrain x rock groups, 12 runs
named like the demo's bags, two model splits of about 500 frames) and of a report rendered from the
known store with a fitted model (the real pipeline)."""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import numpy as np
import pytest
from demolike import TRUE_VOLUME_M3, demo_like_context
from knownstore import make_known_store
from matplotlib.axes import Axes
from matplotlib.backend_bases import RendererBase
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PathCollection
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle
from matplotlib.text import Text
from matplotlib.transforms import Bbox

from workbench.app.report import build_context
from workbench.report import (
    ReportContext,
    ReportFigure,
    choose_band_runs,
    choose_replays,
    replay_section,
    report_style,
    section_figures,
)
from workbench.report.render import FIGURE_ROOM_IN

TOL_PX = 0.5  # boxes that merely touch do not overlap


def overlap(a: Bbox, b: Bbox) -> bool:
    return a.x0 < b.x1 - TOL_PX and b.x0 < a.x1 - TOL_PX and a.y0 < b.y1 - TOL_PX and b.y0 < a.y1 - TOL_PX


def drawn(fig: Figure) -> RendererBase:
    FigureCanvasAgg(fig)
    with report_style():
        fig.canvas.draw()
    return fig.canvas.get_renderer()  # type: ignore[attr-defined,no-any-return]


def shown(t: Text) -> bool:
    return t.get_visible() and bool(t.get_text().strip())


def tick_labels(ax: Axes) -> Iterator[tuple[str, list[Text]]]:
    """The tick labels drawn on each axis of ``ax`` (major and minor, inside the view)."""
    for name, axis in (("x", ax.xaxis), ("y", ax.yaxis)):
        if not ax.axison or not axis.get_visible():
            continue
        ticks = axis._update_ticks()  # the ticks the axis draws (public getters include stale ones)
        yield name, [lab for t in ticks for lab in (t.label1, t.label2) if shown(lab)]


def axes_of(fig: Figure) -> list[Axes]:
    return [ax for ax in fig.get_axes() if ax.get_visible()]


def titles(fig: Figure) -> list[Text]:
    found = [t for ax in axes_of(fig) for t in (ax.title, ax._left_title, ax._right_title) if shown(t)]
    sup = fig._suptitle
    return found + ([sup] if sup is not None and shown(sup) else [])


def texts(fig: Figure) -> list[Text]:
    """Every text the figure draws: titles, axis labels, tick labels, annotations, legend texts."""
    found = titles(fig) + [t for t in fig.texts if shown(t)]
    for ax in axes_of(fig):
        found += [t for t in ax.texts if shown(t)]
        if ax.axison:
            found += [lab for lab in (ax.xaxis.label, ax.yaxis.label) if shown(lab)]
            found += [lab for _, labels in tick_labels(ax) for lab in labels]
    for leg in legends(fig):
        found += [t for t in [*leg.get_texts(), leg.get_title()] if shown(t)]
    return found


def legends(fig: Figure) -> list[Legend]:
    found = [leg for leg in fig.legends if leg.get_visible()]
    return found + [ax.get_legend() for ax in axes_of(fig) if ax.get_legend() is not None]


def data_points(ax: Axes) -> np.ndarray:
    """Display coordinates (n, 2) of the data points drawn in ``ax``: line vertices and markers in
    data coordinates, scatter points; those outside the axes are not drawn and left out."""
    pts = [np.empty((0, 2))]
    for line in ax.lines:
        in_data = line.get_transform().contains_branch(ax.transData)
        if isinstance(line, Line2D) and line.get_visible() and in_data:
            xy = np.asarray(line.get_xydata(), dtype=float)
            pts.append(line.get_transform().transform(xy[np.isfinite(xy).all(axis=1)]))
    for coll in ax.collections:
        if isinstance(coll, PathCollection) and coll.get_visible():
            xy = np.asarray(coll.get_offsets(), dtype=float)
            if xy.size:
                pts.append(coll.get_offset_transform().transform(xy[np.isfinite(xy).all(axis=1)]))
    out = np.concatenate(pts)
    box = ax.bbox
    inside = (out[:, 0] >= box.x0) & (out[:, 0] <= box.x1) & (out[:, 1] >= box.y0) & (out[:, 1] <= box.y1)
    return out[inside]


def bars(ax: Axes, renderer: RendererBase) -> list[Bbox]:
    return [p.get_window_extent(renderer) for p in ax.patches
            if isinstance(p, Rectangle) and p.get_visible() and p.get_width() and p.get_height()]


def figures(ctx: ReportContext) -> list[ReportFigure]:
    return [f for s in ctx.sections for f in section_figures(s)]


@pytest.fixture(scope="module")
def demo_figures() -> list[tuple[ReportFigure, RendererBase]]:
    figs = figures(demo_like_context())
    return [(f, drawn(f.figure)) for f in figs]


@pytest.fixture(scope="module")
def known_figures(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[ReportFigure, RendererBase]]:
    """The figures of the known store's report (without a model: the demo-sized context has the
    model's figures, and a fit here would cost more than every check of this file)."""
    ctx = build_context(make_known_store(tmp_path_factory.mktemp("layout") / "known"))
    return [(f, drawn(f.figure)) for f in figures(ctx)]


@pytest.fixture(scope="module")
def ensemble_figures() -> list[tuple[ReportFigure, RendererBase]]:
    """The replay figures of a demo-sized ensemble replay (issue 17): 90 runs, 33 held, K = 16, the
    band of a held and a moved push, bag names as titles."""
    rng = np.random.default_rng(0)
    ens = [{"run_id": f"{i:02d}c7f8f9a2e5a6006b588035", "params_hash": "p1", "status": "ok", "rmse_n": 1.0,
            "ensemble_k": 16, "band_coverage": 1.0 if i < 33 else float(rng.uniform(0.4, 1.0)),
            "band_width_n": 3.0, "p_moved": 0.0 if i < 33 else float(rng.choice([0.8125, 0.9375, 1.0])),
            "peak_crps_n": 0.5, "plateau_crps_n": 0.4, "nrmse_50ms": 0.02, "moved_log": i >= 33,
            "moved_sim": i >= 33} for i in range(90)]
    names = {r["run_id"]: f"sim_uphill_rock{i % 6}_run{i:03d}" for i, r in enumerate(ens)}
    chosen = choose_replays(ens, 12)
    band_chosen = choose_band_runs(ens)
    def force(i: int) -> float:
        return 25.0 * min(i / 40, 1)
    samples = {r: [{"stamp_ns": i * 10_000_000, "f_log_n": force(i), "f_sim_n": force(i) * 0.9}
                   for i in range(300)] for r, _ in chosen}
    bands = {r: [{"stamp_ns": i * 10_000_000, "f_log_n": force(i) + float(rng.normal(0, 0.5)),
                  "f_q05_n": force(i) * 0.8, "f_q50_n": force(i), "f_q95_n": force(i) * 1.2}
                 for i in range(300)] for r, _ in band_chosen}
    s = replay_section(ens, chosen, samples, trace_points=200, max_traces=12, names=names, ensemble=ens,
                       band_chosen=band_chosen, band_samples=bands)
    figs = section_figures(s)
    assert {f.name for f in figs} == {"replay_traces", "replay_bands", "replay_coverage"}
    return [(f, drawn(f.figure)) for f in figs]


@pytest.fixture(params=["demo_figures", "known_figures", "ensemble_figures"])
def drawn_figures(request: pytest.FixtureRequest) -> list[tuple[ReportFigure, RendererBase]]:
    return request.getfixturevalue(request.param)  # type: ignore[no-any-return]


def test_the_demo_sized_context_draws_every_figure_of_the_report(demo_figures) -> None:
    assert {f.name for f, _ in demo_figures} == {
        "campaign_runs", "force_by_terrain_rock", "coefficients", "feature_effects",
        "prediction_along_approach", "theta_by_terrain",
        "volume_by_rock", "force_traces", "quality_run", "quality_random", "vpp_classes", "replay_traces"}


def test_every_figure_fits_a_pdf_page_at_its_own_size(demo_figures) -> None:
    room_w, room_h = FIGURE_ROOM_IN
    sizes = [(f.name, *(float(v) for v in f.figure.get_size_inches())) for f, _ in demo_figures]
    too_big = [(name, w, h) for name, w, h in sizes if w > room_w or h > room_h]
    assert too_big == []  # a shrunk figure keeps its font sizes: its texts would crowd


def test_no_two_tick_labels_of_an_axis_overlap(drawn_figures) -> None:
    problems = []
    for fig, renderer in drawn_figures:
        for i, ax in enumerate(axes_of(fig.figure)):
            for name, labels in tick_labels(ax):
                boxes = [(lab.get_text(), lab.get_window_extent(renderer)) for lab in labels]
                problems += [f"{fig.name}, axes {i} ({ax.get_title()!r}), {name} axis: {ta!r} and {tb!r}"
                             for (ta, a), (tb, b) in itertools.combinations(boxes, 2) if overlap(a, b)]
    assert problems == [], "overlapping tick labels"


def test_every_text_lies_inside_its_figure(drawn_figures) -> None:
    problems = []
    for fig, renderer in drawn_figures:
        frame = fig.figure.bbox.padded(1.0)
        for t in texts(fig.figure):
            box = t.get_window_extent(renderer)
            if not (frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1):
                problems.append(f"{fig.name}: {t.get_text()!r}")
    assert problems == [], "texts cut off at the figure's edge"


def test_titles_overlap_no_title_label_or_tick_label(drawn_figures) -> None:
    problems = []
    for fig, renderer in drawn_figures:
        heads = [(t.get_text(), t.get_window_extent(renderer)) for t in titles(fig.figure)]
        others = [(t.get_text(), t.get_window_extent(renderer)) for t in texts(fig.figure)
                  if t not in titles(fig.figure)]
        pairs = itertools.chain(itertools.combinations(heads, 2), itertools.product(heads, others))
        for (ta, a), (tb, b) in pairs:
            if overlap(a, b):
                problems.append(f"{fig.name}: title {ta!r} overlaps {tb!r}")
    assert problems == [], "titles over other texts"


def test_no_legend_covers_a_data_point_or_a_bar(drawn_figures) -> None:
    problems = []
    for fig, renderer in drawn_figures:
        for leg in legends(fig.figure):
            box = leg.get_window_extent(renderer)
            for ax in axes_of(fig.figure):
                pts = data_points(ax)
                x, y = pts[:, 0], pts[:, 1]
                covered = (x > box.x0) & (x < box.x1) & (y > box.y0) & (y < box.y1)
                if covered.any():
                    problems.append(f"{fig.name}: a legend covers {int(covered.sum())} data point(s) of axes "
                                    f"{ax.get_title()!r}")
                if any(overlap(box, b) for b in bars(ax, renderer)):
                    problems.append(f"{fig.name}: a legend covers a bar of axes {ax.get_title()!r}")
    assert problems == [], "legends over the data"


def test_the_volume_figure_has_a_log_axis_and_the_rocks_in_the_order_of_their_true_volume(demo_figures):
    [(fig, _)] = [(f, r) for f, r in demo_figures if f.name == "volume_by_rock"]
    [ax] = fig.figure.get_axes()
    assert ax.get_yscale() == "log"
    labels = [t.get_text().split(" ")[0] for t in ax.get_legend().get_texts()][: len(TRUE_VOLUME_M3)]
    assert labels == sorted(TRUE_VOLUME_M3, key=TRUE_VOLUME_M3.__getitem__)
    dashed = sorted(line.get_ydata()[0] for line in ax.lines if line.get_linestyle() == "--" and
                    len(line.get_ydata()))
    assert dashed == pytest.approx(sorted(TRUE_VOLUME_M3.values()))


def test_the_calibration_panel_shows_the_frames_of_each_bin(demo_figures):
    [(fig, _)] = [(f, r) for f, r in demo_figures if f.name == "quality_run"]
    hist = [ax for ax in fig.figure.get_axes() if ax.get_ylabel() == "frames"]
    assert len(hist) == 1
    heights = sorted(p.get_height() for p in hist[0].patches)
    written = sorted(float(t.get_text()) for t in hist[0].texts)
    assert heights == written
    assert min(heights) >= 20
