"""Figures of the report sections, drawn from the section tables only (no store access).

:func:`section_figures` maps a :class:`~workbench.report.context.Section` to its figures; each
figure is a :class:`ReportFigure`: a file stem, a one-line title and a matplotlib ``Figure`` (made
without pyplot, so nothing global is touched).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from workbench.report.claims import claims_figures
from workbench.report.context import DataTable, Section, format_number
from workbench.report.dependency import approach_figure, effect_figure
from workbench.report.generalisation import generalisation_figures
from workbench.report.style import NEGATIVE, POSITIVE, colour, report_style

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["ReportFigure", "section_figures"]


@dataclass(frozen=True)
class ReportFigure:
    """One figure: ``name`` (file stem, unique in a report), ``title`` and the matplotlib figure."""

    name: str
    title: str
    figure: Figure


def _new(width_in: float, height_in: float) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in))


def _groups(table: DataTable, *keys: str) -> list[tuple[Any, ...]]:
    """Distinct values of ``keys`` in first-seen order."""
    seen: dict[tuple[Any, ...], None] = {}
    cols = [table.column(k) for k in keys]
    for vals in zip(*cols, strict=True):
        seen.setdefault(tuple(vals), None)
    return list(seen)


def _f(v: object) -> float:
    """A cell as a float (None and non-numbers: NaN)."""
    if isinstance(v, bool | int | float):
        return float(v)
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            return math.nan
    return math.nan


def _label(v: object) -> str:
    return "(unset)" if v is None else str(v)


def _grouped_bars(
    ax: Axes,
    table: DataTable,
    outer: str,
    inner: str,
    value: str,
    err: str | None,
    note: Callable[[Mapping[str, Any]], str] | None,
    ylabel: str,
) -> None:
    """Bars of ``value`` per ``outer`` group (x positions), one bar per ``inner`` value (colours);
    ``note``: the text written above each bar (its counts). The legend goes outside the axes."""
    outers = [g[0] for g in _groups(table, outer)]
    inners = [g[0] for g in _groups(table, inner)]
    width = 0.8 / max(len(inners), 1)
    recs = {(r[outer], r[inner]): r for r in table.records()}
    tops = [0.0]
    for j, inn in enumerate(inners):
        xs, ys, es, notes = [], [], [], []
        for i, out in enumerate(outers):
            rec = recs.get((out, inn))
            if rec is None:
                continue
            xs.append(i - 0.4 + width * (j + 0.5))
            ys.append(_f(rec[value]))
            e = _f(rec[err]) if err else math.nan
            es.append(e if math.isfinite(e) else 0.0)
            notes.append(note(rec) if note else "")
        ax.bar(
            xs,
            ys,
            width=width * 0.95,
            color=colour(j),
            label=_label(inn),
            yerr=es if err else None,
            capsize=3,
            error_kw={"elinewidth": 1.0},
        )
        for x, y, e, text in zip(xs, ys, es, notes, strict=True):
            top = (y if math.isfinite(y) else 0.0) + e
            tops.append(top)
            if text:
                ax.annotate(text, (x, top), xytext=(0, 3), textcoords="offset points", ha="center",
                            va="bottom", fontsize=7, rotation=90)
    if note:  # room above the tallest bar for its rotated note
        ax.set_ylim(0.0, max(tops) * 1.3 or 1.0)
    ax.set_xticks(range(len(outers)), [_label(o) for o in outers])
    ax.set_ylabel(ylabel)
    if len(inners) > 1 or inners != [None]:
        ax.legend(title=inner, loc="upper left", bbox_to_anchor=(1.0, 1.0))


def _campaign(section: Section) -> list[ReportFigure]:
    fig = _new(9.0, 3.6)
    ax1, ax2 = fig.subplots(1, 2, width_ratios=(2.2, 1.0))
    t = section.table("runs_by_terrain_rock")
    _grouped_bars(ax1, t, "terrain", "rock", "n_runs", None, None, "runs (count)")
    ax1.set_xlabel("terrain (label)")
    ax1.set_title("Runs by terrain and rock")
    cov = section.table("label_coverage")
    statuses = [str(s) for s in cov.column("status")]
    counts = cov.floats("n_runs")
    y = np.arange(len(statuses))[::-1]
    ax2.barh(y, counts, color=[colour(i) for i in range(cov.n_rows)])
    for yy, n in zip(y, counts, strict=True):
        ax2.annotate(f"{n:.0f}", (n, yy), xytext=(3, 0), textcoords="offset points", va="center", fontsize=8)
    ax2.set_yticks(y, statuses)
    ax2.set_xlim(0.0, 1.2 * max(counts, default=0.0) or 1.0)
    ax2.xaxis.set_major_locator(_max_ticks(4))
    ax2.set_xlabel("runs (count)")
    ax2.set_ylabel("label status")
    ax2.set_title("Label coverage")
    return [ReportFigure("campaign_runs", "Runs by terrain and rock, and label coverage", fig)]


def _force_note(rec: Mapping[str, Any]) -> str:
    held = rec.get("n_held")
    n = f"n={rec['n_runs']}"
    return f"{n}, {held} held" if isinstance(held, int) and held else n


def _force(section: Section) -> list[ReportFigure]:
    fig = _new(9.0, 4.4)
    ax = fig.subplots()
    t = section.table("force_by_terrain_rock")
    _grouped_bars(ax, t, "terrain", "rock", "mean_f_max_n", "std_f_max_n", _force_note,
                  "peak push force f_max (N)")
    delta = section.facts.get("delta_n")
    if isinstance(delta, int | float):
        ax.axhline(
            float(delta),
            color="black",
            linestyle="--",
            linewidth=1.2,
            label=f"force limit δ = {format_number(float(delta))} N\n(the arm's cap on the\n"
            "push-direction force)",
        )
        handles, labels = ax.get_legend_handles_labels()
        ax.legend(handles, labels, title="rock", loc="upper left", bbox_to_anchor=(1.0, 1.0))
        fig.supxlabel(
            "f_max is the peak |F| of the whole tared force: its push-direction part is capped at δ, the "
            "sideways and vertical force\nthe tool holds against the rock are not, so a push stopped "
            "at the limit reads above δ. Held: runs whose rock did not move.",
            fontsize=8, color="#333333",
        )
    ax.set_xlabel("terrain (label)")
    ax.set_title("Mean ± std of run f_max by terrain and rock")
    return [ReportFigure("force_by_terrain_rock", "Peak push force by terrain and rock", fig)]


def _dependency(section: Section) -> list[ReportFigure]:
    out = []
    if any(t.name == "coefficients" for t in section.tables):
        out.append(ReportFigure("coefficients", "Standardised coefficients with posterior std",
                                _coefficients(section.table("coefficients"))))
    effects = effect_figure(section)
    if effects is not None:
        out.append(ReportFigure("feature_effects", "Effect of each feature on the predicted force", effects))
    approach = approach_figure(section)
    if approach is not None:
        out.append(ReportFigure("prediction_along_approach",
                                "Predicted force frame by frame along the approach", approach))
    return out


def _coefficients(t: DataTable) -> Figure:
    names = [str(v) for v in t.column("feature")]
    coef = np.array(t.floats("coef"))
    std = np.array(t.floats("std"))
    collinear = [bool(v) for v in t.column("collinear")] if "collinear" in t.columns else [False] * len(names)
    fig1 = _new(7.0, max(2.5, 0.32 * len(names) + 1.2))
    ax = fig1.subplots()
    y = np.arange(len(names))[::-1]
    bars = ax.barh(y, coef, xerr=std, color=[POSITIVE if c >= 0 else NEGATIVE for c in coef], capsize=3)
    for bar, flagged in zip(bars, collinear, strict=True):
        if flagged:  # collinear: the sign of this one coefficient is not determined by the data
            bar.set_hatch("///")
            bar.set_edgecolor("black")
    ax.set_yticks(y, names)
    ax.axvline(0.0, color="black", linewidth=0.8)
    ax.set_xlabel("standardised coefficient (N per feature std), ± posterior std")
    ax.set_ylabel("feature")
    ax.set_title("Model coefficients (blue: raises force, vermillion: lowers it)")
    return fig1


def _running(
    section: Section,
    table: str,
    key: str,
    value: str,
    mean: str,
    std: str,
    ylabel: str,
    order: Sequence[Any] | None,
    expected: tuple[float, str] | None,
    name: str,
    title: str,
    truth: Mapping[Any, float] | None = None,
    log: bool = False,
) -> list[ReportFigure]:
    """Running mean ± std per group; ``truth``: group -> its true value (a dashed line in the group's
    colour); ``log``: a log value axis (values ≤ 0 are not drawn, the band stops at the axis)."""
    t = section.table(table)
    groups = list(order) if order is not None else [g[0] for g in _groups(t, key)]
    fig = _new(9.0, 4.2)
    ax = fig.subplots()
    recs = t.records()
    positive = [v for v in (_f(r[value]) for r in recs) if v > 0]
    positive += [v for v in (truth or {}).values() if v > 0]
    floor = min(positive) / 1.5 if log and positive else None
    for i, g in enumerate(groups):
        rows = [r for r in recs if r[key] == g]
        if not rows:
            continue
        k = np.array([_f(r["k"]) for r in rows])
        m = np.array([_f(r[mean]) for r in rows])
        s = np.nan_to_num(np.array([_f(r[std]) for r in rows]))
        v = np.array([_f(r[value]) for r in rows])
        lo = m - s
        if floor is not None:
            v = np.where(v > 0, v, np.nan)
            m = np.where(m > 0, m, np.nan)
            lo = np.where(lo > floor, lo, floor)
        true = (truth or {}).get(g)
        label = f"{_label(g)} ({len(rows)} frames"
        label += f"; true {format_number(true, 2)} m³)" if true is not None else ")"
        ax.plot(k, v, ".", color=colour(i), alpha=0.25, markersize=3)
        ax.plot(k, m, color=colour(i), label=label)
        ax.fill_between(k, lo, m + s, color=colour(i), alpha=0.2, linewidth=0)
        if true is not None:
            ax.axhline(true, color=colour(i), linestyle="--", linewidth=1.2)
    if truth:
        ax.plot([], [], color="black", linestyle="--", linewidth=1.2, label="true volume (dashed)")
    if expected is not None:
        ax.axhline(expected[0], color="black", linestyle="--", linewidth=1.0, label=expected[1])
    if floor is not None:
        ax.set_yscale("log")
        ax.set_ylim(bottom=floor)
    ax.set_xlabel("frame number within the group (frames in run order)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0))
    return [ReportFigure(name, title, fig)]


def _slope(section: Section) -> list[ReportFigure]:
    return _running(
        section,
        "theta_running",
        "terrain",
        "theta_rad",
        "running_mean_rad",
        "running_std_rad",
        "surface angle θ (rad)",
        None,
        (math.pi / 2, "flat ground: π/2"),
        "theta_by_terrain",
        "Running mean ± std of θ by terrain",
    )


def _volume(section: Section) -> list[ReportFigure]:
    summary = section.table("volume_summary")
    truth: dict[Any, float] = {}
    if "true_m3" in summary.columns:
        truth = {r["rock"]: _f(r["true_m3"]) for r in summary.records() if math.isfinite(_f(r["true_m3"]))}
    return _running(
        section,
        "volume_running",
        "rock",
        "volume_m3",
        "running_mean_m3",
        "running_std_m3",
        "estimated volume V (m³, log scale)",
        summary.column("rock"),
        None,
        "volume_by_rock",
        "Running mean ± std of V by rock" + (", rocks by true volume" if truth else ""),
        truth,
        log=True,
    )


def _panel_title(run: object, rows: Sequence[Mapping[str, Any]]) -> str:
    """A run's panel title: its bag name, else the start of its id."""
    name = rows[0].get("name") if rows else None
    return str(name) if name else str(run)[:12]


def _grid(n: int) -> tuple[int, int]:
    cols = min(4, max(n, 1))
    return math.ceil(n / cols), cols


def _traces(section: Section) -> list[ReportFigure]:
    t = section.table("traces")
    ev = section.table("events")
    runs = [g[0] for g in _groups(t, "run_id")]
    rows, cols = _grid(len(runs))
    fig = _new(2.6 * cols, 2.0 * rows + 0.6)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    recs = t.records()
    events = ev.records()
    for ax, run in zip(axes, runs, strict=False):
        rr = [r for r in recs if r["run_id"] == run]
        ax.plot([r["t_s"] for r in rr], [r["force_n"] for r in rr], color=colour(0), linewidth=1.0)
        for e in (e for e in events if e["run_id"] == run):
            ax.axvspan(_f(e["onset_s"]), _f(e["end_s"]), color=colour(1), alpha=0.2)
            ax.axvline(_f(e["onset_s"]), color=colour(2), linestyle="--", linewidth=1.0)
            ax.plot([e["peak_s"]], [e["peak_force_n"]], "v", color=colour(5), markersize=6)
        ax.set_title(_panel_title(run, rr), fontsize=9)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("|F| (N)")
    for ax in axes[len(runs) :]:
        ax.set_axis_off()
    fig.suptitle("Force magnitude per run: window shaded, onset dashed, peak ▼")
    return [ReportFigure("force_traces", "Force traces with push events", fig)]


def _quality(section: Section) -> list[ReportFigure]:
    out = []
    pred = section.table("predictions").records()
    conf = section.table("confusion").records()
    cal = section.table("calibration").records()
    splits = [str(g[0]) for g in _groups(section.table("predictions"), "split")]
    delta = _f(section.facts.get("delta_n") or 20.0)
    d = format_number(delta)
    for split in splits:
        rows = [r for r in pred if r["split"] == split]
        y = np.array([_f(r["f_max_n"]) for r in rows])
        m = np.array([_f(r["f_pred_n"]) for r in rows])
        s = np.array([_f(r["f_std_n"]) for r in rows])
        held = np.array([bool(r.get("held")) for r in rows], dtype=bool)
        fig = _new(9.0, 7.0)
        grid = fig.add_gridspec(2, 2)
        a1, a2, a3 = (fig.add_subplot(grid[i, j]) for i, j in ((0, 0), (0, 1), (1, 0)))
        cal_grid = grid[1, 1].subgridspec(2, 1, height_ratios=(3.0, 1.2))
        a4 = fig.add_subplot(cal_grid[0])
        a5 = fig.add_subplot(cal_grid[1], sharex=a4)
        # rocks that held: the actual value is a lower bound and the prediction (the force the push
        # needs) can be far above it; the axis stops at twice the largest actual or delta
        top = 2.0 * float(np.nanmax(np.r_[y, delta]))
        ex = ~held
        a1.errorbar(
            y[ex],
            m[ex],
            yerr=1.96 * s[ex],
            fmt="o",
            markersize=3,
            color=colour(0),
            ecolor=colour(4),
            elinewidth=0.8,
            alpha=0.8,
            label="moved: prediction ± 95 % interval",
        )
        if held.any():
            a1.scatter(y[held], np.minimum(m[held], top), marker="^", s=18, facecolors="none",
                       edgecolors=colour(1), linewidths=0.8,
                       label="held: actual is a lower bound (top edge: beyond the axis)")
        lo = float(np.nanmin(np.r_[y, m, 0.0]))
        a1.plot([lo, top], [lo, top], color="black", linewidth=0.8, label="y = x")
        a1.set_ylim(lo - 1.0, top * 1.03)
        a1.axvline(delta, color="black", linestyle="--", linewidth=0.8)
        a1.axhline(delta, color="black", linestyle="--", linewidth=0.8, label=f"force limit δ = {d} N")
        a1.set_xlabel("actual f_max (N)")
        a1.set_ylabel("predicted f_max (N)")
        a1.set_title("Predicted vs actual")
        resid = np.where(held, np.maximum(y - m, 0.0), y - m)
        a2.scatter(np.minimum(m[ex], top), resid[ex], s=8, color=colour(0))
        if held.any():
            a2.scatter(np.minimum(m[held], top), resid[held], s=14, marker="^", facecolors="none",
                       edgecolors=colour(1), linewidths=0.8)
        a2.axhline(0.0, color="black", linewidth=0.8)
        a2.set_xlabel("predicted f_max (N)")
        a2.set_ylabel("residual actual − predicted (N)\n(held: shortfall below the bound)")
        a2.set_title("Residuals")
        labels = ("pushable", "not_pushable")
        mat = np.zeros((2, 2))
        for r in conf:
            if r["split"] == split:
                mat[labels.index(str(r["actual"])), labels.index(str(r["predicted"]))] = _f(r["n"])
        a3.imshow(mat, cmap="Blues")
        a3.grid(visible=False)
        for i in range(2):
            for j in range(2):
                a3.text(
                    j,
                    i,
                    f"{int(mat[i, j])}",
                    ha="center",
                    va="center",
                    color="white" if mat[i, j] > mat.max() / 2 else "black",
                    fontsize=11,
                )
        a3.set_xticks([0, 1], ["pushable", "not pushable"])
        a3.set_yticks([0, 1], ["pushable", "not pushable"])
        a3.set_xlabel("predicted (frames)")
        a3.set_ylabel(f"actual: moved, f_max ≤ {d} N (frames)")
        a3.set_title("Confusion matrix at δ")
        _calibration(a4, a5, [r for r in cal if r["split"] == split])
        handles, names = a1.get_legend_handles_labels()
        more, more_names = a4.get_legend_handles_labels()
        fig.legend([*handles, *more], [*names, *more_names], loc="outside lower center", ncols=2,
                   fontsize=8)
        fig.suptitle(f"Model quality on the {split} split's test side ({len(rows)} frames)")
        out.append(ReportFigure(f"quality_{split}", f"Model quality, {split} split", fig))
    return out


def _calibration(ax: Axes, hist: Axes, rows: Sequence[Mapping[str, Any]]) -> None:
    """The calibration curve (observed share per bin ± its 95 % interval) on ``ax`` and the frames
    per bin on ``hist`` under it."""
    full = [r for r in rows if r["n"]]
    ax.plot([0, 1], [0, 1], color="black", linewidth=0.8, label="perfect calibration")
    x = np.array([_f(r["mean_p"]) for r in full])
    obs = np.array([_f(r["observed_pushable"]) for r in full])
    if full and "ci95_lo" in full[0]:
        ci = np.array([[_f(r["ci95_lo"]) for r in full], [_f(r["ci95_hi"]) for r in full]])
        err = np.clip(np.abs(ci - obs), 0.0, None)
    else:
        err = None
    ax.errorbar(x, obs, yerr=err, fmt="o-", color=colour(5), markersize=4, capsize=2, elinewidth=0.8,
                label="observed share pushable per bin ± 95 %")
    ax.set_xlim(0, 1)
    ax.set_ylim(-0.02, 1.02)
    ax.tick_params(labelbottom=False)
    ax.set_ylabel("observed share\npushable (fraction)")
    ax.set_title("P(pushable) calibration")
    lo = np.array([_f(r["bin_lo"]) for r in rows])
    hi = np.array([_f(r["bin_hi"]) for r in rows])
    n = np.array([_f(r["n"]) for r in rows])
    hist.bar(lo, n, width=hi - lo, align="edge", color=colour(5), alpha=0.45, edgecolor="white")
    for a, b, k in zip(lo, hi, n, strict=True):
        hist.annotate(f"{k:.0f}", ((a + b) / 2, k), xytext=(0, 1), textcoords="offset points", ha="center",
                      va="bottom", fontsize=7)
    hist.set_ylim(0, 1.45 * max(n.max(initial=0.0), 1.0))
    hist.yaxis.set_major_locator(_max_ticks(3))
    hist.set_xlabel("predicted P(pushable) (probability)")
    hist.set_ylabel("frames")


def _max_ticks(n: int) -> Any:
    from matplotlib.ticker import MaxNLocator

    return MaxNLocator(n, integer=True)


def _vpp(section: Section) -> list[ReportFigure]:
    counts = section.table("vpp_counts")
    groups = [
        f"{_label(t)} · {_label(r)}"
        for t, r in zip(counts.column("terrain"), counts.column("rock"), strict=True)
    ]
    fig = _new(9.0, max(4.0, 0.2 * len(groups) + 1.6))
    ax1, ax2 = fig.subplots(1, 2, width_ratios=(2.0, 1.0))
    y = np.arange(len(groups))[::-1]
    left = np.zeros(len(groups))
    for i, cls in enumerate(("S", "P", "O")):
        vals = np.array(counts.floats(cls))
        ax1.barh(y, vals, left=left, color=colour(i), label=cls)
        left += vals
    ax1.set_yticks(y, groups, fontsize=8)
    ax1.set_ylim(-0.6, len(groups) - 0.4)
    ax1.set_ylabel("terrain · rock (labels)")
    ax1.set_xlabel("target-obstacle frames (count)")
    ax1.set_title("VPP class counts")
    ax1.legend(title="VPP class", loc="upper left", bbox_to_anchor=(1.0, 1.0))
    agree = section.table("vpp_agreement").records()
    classes = ("S", "P", "O")
    outcomes = [o for o in ("moved", "not_moved", "unknown") if any(r["outcome"] == o for r in agree)]
    mat = np.zeros((3, len(outcomes)))
    for r in agree:
        if r["vpp_class"] in classes and r["outcome"] in outcomes:
            mat[classes.index(str(r["vpp_class"])), outcomes.index(str(r["outcome"]))] = _f(r["n_frames"])
    ax2.imshow(mat, cmap="Blues", aspect="auto")
    ax2.grid(visible=False)
    for i in range(3):
        for j, o in enumerate(outcomes):
            wrong = o != "unknown" and (classes[i] == "S") == (o == "moved")
            ax2.text(
                j,
                i,
                f"{int(mat[i, j])}" + ("\n(wrong)" if wrong and mat[i, j] else ""),
                ha="center",
                va="center",
                fontsize=8,
                color="white" if mat[i, j] > mat.max() / 2 else "black",
            )
    ax2.set_xticks(range(len(outcomes)), [{"not_moved": "held"}.get(o, o) for o in outcomes])
    ax2.set_yticks([0, 1, 2], list(classes))
    ax2.set_xlabel("true outcome of the run")
    ax2.set_ylabel("VPP class (frames)")
    ax2.set_title("VPP vs outcome")
    return [ReportFigure("vpp_classes", "VPP classes and agreement with the true outcome", fig)]


def _replay(section: Section) -> list[ReportFigure]:
    t = section.table("replay_traces")
    runs = [g[0] for g in _groups(t, "run_id")]
    rows, cols = _grid(len(runs))
    fig = _new(2.6 * cols, 2.0 * rows + 0.6)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    recs = t.records()
    for ax, run in zip(axes, runs, strict=False):
        rr = [r for r in recs if r["run_id"] == run]
        ts = [r["t_s"] for r in rr]
        ax.plot(ts, [r["f_log_n"] for r in rr], color=colour(0), label="logged")
        ax.plot(ts, [r["f_sim_n"] for r in rr], color=colour(5), linestyle="--", label="twin")
        ax.set_title(_panel_title(run, rr), fontsize=9)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("push force (N)")
    if runs:
        fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncols=2)
    for ax in axes[len(runs) :]:
        ax.set_axis_off()
    fig.suptitle("Replay: logged vs simulated push-axis force")
    found = [ReportFigure("replay_traces", "Simulated vs logged force", fig)]
    names = {t.name for t in section.tables}
    if "replay_bands" in names:
        found.append(_replay_bands(section.table("replay_bands"), section.table("replay_ensemble")))
    if "replay_ensemble" in names:
        found.append(_replay_coverage(section.table("replay_ensemble")))
    return found


COVERAGE_TARGET: Final = 0.75
"""The band coverage a moved push should reach (as :data:`workbench.report.traces.COVERAGE_TARGET`)."""


def _replay_bands(bands: DataTable, ensemble: DataTable) -> ReportFigure:
    """The ensemble's 5-95 % band and median with the logged force, one panel per drawn push."""
    runs = [g[0] for g in _groups(bands, "run_id")]
    cover = {r["run_id"]: _f(r["band_coverage"]) for r in ensemble.records()}
    fig = _new(4.2 * max(len(runs), 1), 3.2)
    axes = np.atleast_1d(fig.subplots(1, max(len(runs), 1), squeeze=False)).ravel()
    recs = bands.records()
    for ax, run in zip(axes, runs, strict=False):
        rr = [r for r in recs if r["run_id"] == run]
        ts = np.array([_f(r["t_s"]) for r in rr])
        lo, hi = np.array([_f(r["f_q05_n"]) for r in rr]), np.array([_f(r["f_q95_n"]) for r in rr])
        ax.fill_between(ts, lo, hi, color=colour(5), alpha=0.3, linewidth=0, label="twins 5-95 %")
        ax.plot(ts, [_f(r["f_q50_n"]) for r in rr], color=colour(5), linestyle="--", label="twins median")
        ax.plot(ts, [_f(r["f_log_n"]) for r in rr], color=colour(0), label="logged")
        side = "moved" if rr[0]["moved_log"] else "held"
        coverage = format_number(cover.get(run, math.nan))
        ax.set_title(f"{side}: {_panel_title(run, rr)}\nband coverage {coverage}", fontsize=9)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("push force (N)")
    if runs:
        fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncols=3)
    fig.suptitle("Ensemble replay: band of the twins vs logged force")
    return ReportFigure("replay_bands", "Ensemble band vs logged force, a held and a moved push", fig)


def _replay_coverage(ensemble: DataTable) -> ReportFigure:
    """The moved pushes' band coverage (histogram, the target line) and each run's p_moved by its
    logged outcome (strip plot)."""
    recs = ensemble.records()
    fig = _new(8.0, 3.4)
    ax1, ax2 = fig.subplots(1, 2)
    moved = np.array([_f(r["band_coverage"]) for r in recs if r["moved_log"] is True])
    moved = moved[np.isfinite(moved)]
    ax1.hist(moved, bins=np.linspace(0.0, 1.0, 21), color=colour(5), alpha=0.7, edgecolor="white",
             label="moved pushes")
    ax1.axvline(COVERAGE_TARGET, color="black", linestyle="--", linewidth=1.0,
                label=f"target {COVERAGE_TARGET:g}")
    ax1.set_xlim(0.0, 1.0)
    ax1.yaxis.set_major_locator(_max_ticks(5))
    ax1.set_xlabel("band coverage (fraction of samples)")
    ax1.set_ylabel("moved pushes (count)")
    ax1.set_title(f"Band coverage, {moved.size} moved pushes")
    rng = np.random.default_rng(0)
    for i, (flag, name) in enumerate(((False, "held"), (True, "moved"))):
        p = np.array([_f(r["p_moved"]) for r in recs if r["moved_log"] is flag])
        ax2.scatter(i + rng.uniform(-0.15, 0.15, p.size), p, s=12, color=colour(i), alpha=0.7,
                    label=f"logged {name} ({p.size})")
    ax2.axhline(0.5, color="black", linewidth=0.8, linestyle=":")
    ax2.set_xticks([0, 1], ["held", "moved"])
    ax2.set_xlim(-0.5, 1.5)
    ax2.set_ylim(-0.05, 1.05)
    ax2.set_xlabel("logged outcome")
    ax2.set_ylabel("P(moved) of the ensemble")
    ax2.set_title("Ensemble P(moved) by logged outcome")
    h1, l1 = ax1.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    fig.legend(h1 + h2, l1 + l2, loc="outside lower center", ncols=4)
    fig.suptitle("Ensemble replay: band coverage and P(moved)")
    return ReportFigure("replay_coverage", "Band coverage of the moved pushes and P(moved) by outcome", fig)


_FIGURES: Final[Mapping[str, Callable[[Section], list[ReportFigure]]]] = {
    "campaign": _campaign,
    "force": _force,
    "dependency": _dependency,
    "slope": _slope,
    "volume": _volume,
    "traces": _traces,
    "quality": _quality,
    "generalisation": generalisation_figures,
    "vpp": _vpp,
    "claims": claims_figures,
    "replay": _replay,
}


def section_figures(section: Section) -> list[ReportFigure]:
    """The figures of ``section`` (none when its data is missing), drawn in the report style."""
    if section.missing is not None:
        return []
    with report_style():
        return _FIGURES[section.key](section)
