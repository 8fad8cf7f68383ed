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

from workbench.report.context import DataTable, Section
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
    count: str | None,
    ylabel: str,
) -> None:
    """Bars of ``value`` per ``outer`` group (x positions), one bar per ``inner`` value (colours)."""
    outers = [g[0] for g in _groups(table, outer)]
    inners = [g[0] for g in _groups(table, inner)]
    width = 0.8 / max(len(inners), 1)
    recs = {(r[outer], r[inner]): r for r in table.records()}
    for j, inn in enumerate(inners):
        xs, ys, es, ns = [], [], [], []
        for i, out in enumerate(outers):
            rec = recs.get((out, inn))
            if rec is None:
                continue
            xs.append(i - 0.4 + width * (j + 0.5))
            v = rec[value]
            ys.append(_f(v))
            e = rec[err] if err else None
            es.append(_f(e) if math.isfinite(_f(e)) else 0.0)
            ns.append(rec[count] if count else None)
        bars = ax.bar(
            xs,
            ys,
            width=width * 0.95,
            color=colour(j),
            label=_label(inn),
            yerr=es if err else None,
            capsize=3,
            error_kw={"elinewidth": 1.0},
        )
        if count:
            for bar, n in zip(bars, ns, strict=True):
                ax.annotate(
                    f"n={n}",
                    (bar.get_x() + bar.get_width() / 2, 0),
                    xytext=(0, 2),
                    textcoords="offset points",
                    ha="center",
                    va="bottom",
                    fontsize=7,
                    rotation=90,
                    color="white" if bar.get_height() > 0 else "black",
                )
    ax.set_xticks(range(len(outers)), [_label(o) for o in outers])
    ax.set_ylabel(ylabel)
    if len(inners) > 1 or inners != [None]:
        ax.legend(title=inner, ncols=min(len(inners), 4), loc="upper left", bbox_to_anchor=(1.0, 1.0))


def _campaign(section: Section) -> list[ReportFigure]:
    fig = _new(9.0, 3.6)
    ax1, ax2 = fig.subplots(1, 2, width_ratios=(2.2, 1.0))
    t = section.table("runs_by_terrain_rock")
    _grouped_bars(ax1, t, "terrain", "rock", "n_runs", None, None, "runs (count)")
    ax1.set_xlabel("terrain (label)")
    ax1.set_title("Runs by terrain and rock")
    cov = section.table("label_coverage")
    ax2.bar(
        [str(s) for s in cov.column("status")],
        cov.floats("n_runs"),
        color=[colour(i) for i in range(cov.n_rows)],
    )
    ax2.set_ylabel("runs (count)")
    ax2.set_xlabel("label status")
    ax2.set_title("Label coverage")
    return [ReportFigure("campaign_runs", "Runs by terrain and rock, and label coverage", fig)]


def _force(section: Section) -> list[ReportFigure]:
    fig = _new(9.0, 4.2)
    ax = fig.subplots()
    t = section.table("force_by_terrain_rock")
    _grouped_bars(
        ax, t, "terrain", "rock", "mean_f_max_n", "std_f_max_n", "n_runs", "peak push force f_max (N)"
    )
    delta = section.facts.get("delta_n")
    if isinstance(delta, int | float):
        ax.axhline(
            float(delta),
            color="black",
            linestyle="--",
            linewidth=1.2,
            label=f"force limit δ = {float(delta):g} N",
        )
        handles, labels = ax.get_legend_handles_labels()
        ax.legend(handles, labels, title="rock", loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.set_xlabel("terrain (label)")
    ax.set_title("Mean ± std of run f_max by terrain and rock")
    return [ReportFigure("force_by_terrain_rock", "Peak push force by terrain and rock", fig)]


def _dependency(section: Section) -> list[ReportFigure]:
    t = section.table("coefficients")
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

    fig2 = _new(7.0, max(3.0, 0.36 * len(names) + 1.0))
    ax2 = fig2.subplots()
    ax2.set_axis_off()
    biggest = float(np.nanmax(np.abs(coef))) if coef.size and np.isfinite(coef).any() else 1.0
    biggest = biggest or 1.0
    ys = np.linspace(1.0, 0.0, len(names)) if len(names) > 1 else np.array([0.5])
    target = (0.85, 0.5)
    for name, c, yy in zip(names, coef, ys, strict=True):
        w = 0.5 + 6.0 * abs(c) / biggest if math.isfinite(c) else 0.5
        ax2.plot(
            [0.22, target[0] - 0.05],
            [yy, target[1]],
            color=POSITIVE if c >= 0 else NEGATIVE,
            linewidth=w,
            alpha=0.85,
            solid_capstyle="round",
        )
        ax2.text(0.2, yy, f"{name} ({c:+.2f})", ha="right", va="center", fontsize=9)
    ax2.text(
        target[0],
        target[1],
        "predicted\nf_max (N)",
        ha="left",
        va="center",
        fontsize=10,
        bbox={"boxstyle": "round", "facecolor": "#EEEEEE", "edgecolor": "black"},
    )
    ax2.set_xlim(-0.25, 1.1)
    ax2.set_ylim(-0.08, 1.08)
    ax2.set_title("Dependency graph: edge width |coefficient|, colour sign (blue +, vermillion −)")
    return [
        ReportFigure("coefficients", "Standardised coefficients with posterior std", fig1),
        ReportFigure("dependency_graph", "Features → predicted force", fig2),
    ]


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
) -> list[ReportFigure]:
    t = section.table(table)
    groups = list(order) if order is not None else [g[0] for g in _groups(t, key)]
    fig = _new(9.0, 4.2)
    ax = fig.subplots()
    recs = t.records()
    for i, g in enumerate(groups):
        rows = [r for r in recs if r[key] == g]
        if not rows:
            continue
        k = np.array([_f(r["k"]) for r in rows])
        m = np.array([_f(r[mean]) for r in rows])
        s = np.array([_f(r[std]) for r in rows])
        v = np.array([_f(r[value]) for r in rows])
        ax.plot(k, v, ".", color=colour(i), alpha=0.25, markersize=3)
        ax.plot(k, m, color=colour(i), label=f"{_label(g)} (n={len(rows)} frames)")
        ax.fill_between(
            k, m - np.nan_to_num(s), m + np.nan_to_num(s), color=colour(i), alpha=0.2, linewidth=0
        )
    if expected is not None:
        ax.axhline(expected[0], color="black", linestyle="--", linewidth=1.0, label=expected[1])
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
    return _running(
        section,
        "volume_running",
        "rock",
        "volume_m3",
        "running_mean_m3",
        "running_std_m3",
        "estimated volume V (m³)",
        summary.column("rock"),
        None,
        "volume_by_rock",
        "Running mean ± std of V by rock",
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
    for split in splits:
        rows = [r for r in pred if r["split"] == split]
        y = np.array([_f(r["f_max_n"]) for r in rows])
        m = np.array([_f(r["f_pred_n"]) for r in rows])
        s = np.array([_f(r["f_std_n"]) for r in rows])
        held = np.array([bool(r.get("held")) for r in rows], dtype=bool)
        fig = _new(9.0, 7.0)
        (a1, a2), (a3, a4) = fig.subplots(2, 2)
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
        a1.axhline(delta, color="black", linestyle="--", linewidth=0.8, label=f"δ = {delta:g} N")
        a1.set_xlabel("actual f_max (N)")
        a1.set_ylabel("predicted f_max (N)")
        a1.set_title("Predicted vs actual")
        a1.legend(fontsize=7, loc="upper left")
        resid = np.where(held, np.maximum(y - m, 0.0), y - m)
        a2.scatter(np.minimum(m[ex], top), resid[ex], s=8, color=colour(2), label="moved")
        if held.any():
            a2.scatter(np.minimum(m[held], top), resid[held], s=14, marker="^", facecolors="none",
                       edgecolors=colour(1), linewidths=0.8, label="held (shortfall below the bound)")
            a2.legend(fontsize=7)
        a2.axhline(0.0, color="black", linewidth=0.8)
        a2.set_xlabel("predicted f_max (N)")
        a2.set_ylabel("residual actual − predicted (N)")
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
        a3.set_ylabel(f"actual: moved, f_max ≤ {delta:g} N (frames)")
        a3.set_title("Confusion matrix at δ")
        crow = [r for r in cal if r["split"] == split and r["n"]]
        a4.plot([0, 1], [0, 1], color="black", linewidth=0.8, label="perfect calibration")
        a4.plot(
            [r["mean_p"] for r in crow],
            [r["observed_pushable"] for r in crow],
            "o-",
            color=colour(5),
            label="binned frames",
        )
        a4.set_xlim(0, 1)
        a4.set_ylim(0, 1)
        a4.set_xlabel("predicted P(pushable) (probability)")
        a4.set_ylabel("observed share pushable (fraction)")
        a4.set_title("P(pushable) calibration")
        a4.legend(fontsize=7)
        fig.suptitle(f"Model quality on the {split} split's test side ({len(rows)} frames)")
        out.append(ReportFigure(f"quality_{split}", f"Model quality, {split} split", fig))
    return out


def _vpp(section: Section) -> list[ReportFigure]:
    counts = section.table("vpp_counts")
    fig = _new(9.0, 4.0)
    ax1, ax2 = fig.subplots(1, 2, width_ratios=(2.0, 1.0))
    groups = [
        f"{_label(t)}\n{_label(r)}"
        for t, r in zip(counts.column("terrain"), counts.column("rock"), strict=True)
    ]
    bottom = np.zeros(len(groups))
    for i, cls in enumerate(("S", "P", "O")):
        vals = np.array(counts.floats(cls))
        ax1.bar(range(len(groups)), vals, bottom=bottom, color=colour(i), label=cls)
        bottom += vals
    ax1.set_xticks(range(len(groups)), groups, fontsize=7)
    ax1.set_xlabel("terrain / rock (labels)")
    ax1.set_ylabel("target-obstacle frames (count)")
    ax1.set_title("VPP class counts")
    ax1.legend(title="VPP class")
    agree = section.table("vpp_agreement").records()
    classes = ("S", "P", "O")
    decisions = ("pushable", "not_pushable")
    mat = np.zeros((3, 2))
    for r in agree:
        if r["vpp_class"] in classes and r["force_decision"] in decisions:
            mat[classes.index(str(r["vpp_class"])), decisions.index(str(r["force_decision"]))] = _f(
                r["n_frames"]
            )
    ax2.imshow(mat, cmap="Blues", aspect="auto")
    ax2.grid(visible=False)
    for i in range(3):
        for j in range(2):
            ax2.text(
                j,
                i,
                f"{int(mat[i, j])}",
                ha="center",
                va="center",
                color="white" if mat[i, j] > mat.max() / 2 else "black",
            )
    ax2.set_xticks([0, 1], ["pushable", "not pushable"])
    ax2.set_yticks([0, 1, 2], list(classes))
    ax2.set_xlabel("force decision (f_max vs δ)")
    ax2.set_ylabel("VPP class (frames)")
    ax2.set_title("VPP vs force")
    return [ReportFigure("vpp_classes", "VPP classes and agreement with the force decision", fig)]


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
        axes[0].legend(fontsize=7)
    for ax in axes[len(runs) :]:
        ax.set_axis_off()
    fig.suptitle("Replay: logged vs simulated push-axis force")
    return [ReportFigure("replay_traces", "Simulated vs logged force", fig)]


_FIGURES: Final[Mapping[str, Callable[[Section], list[ReportFigure]]]] = {
    "campaign": _campaign,
    "force": _force,
    "dependency": _dependency,
    "slope": _slope,
    "volume": _volume,
    "traces": _traces,
    "quality": _quality,
    "vpp": _vpp,
    "replay": _replay,
}


def section_figures(section: Section) -> list[ReportFigure]:
    """The figures of ``section`` (none when its data is missing), drawn in the report style."""
    if section.missing is not None:
        return []
    with report_style():
        return _FIGURES[section.key](section)
