"""The dependency section's effect curves and its predictions along the approach (the study's
Figure 7: how the predicted force depends on the features "at any observed time step").

Effects (partial dependence): each feature of the model swept over its observed range, the 5th to
95th percentile of the training frames, with every other feature held at its median; at each point
the model's predictive mean and 95 % band (:meth:`~workbench.analysis.PushabilityModel.predict`). For
a linear model each curve is a straight line whose slope is the feature's coefficient in original
units; for the Gaussian process it is the slice of its surface through the medians. Approach: for a
few runs (on each terrain one rock that moved and one that held), the prediction with its band frame
by frame from the run's first frame, beside the run's measured f_max.

:func:`dependency_tables` computes the tables from the model and the dataset the app rebuilds
(:func:`~workbench.analysis.build_dataset`'s columns, handed in as :class:`DependencyInputs`);
:func:`effect_figure` and :func:`approach_figure` draw them from the section's tables only.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from workbench.analysis import Z95, PushabilityModel, feature_matrix, p_pushable
from workbench.report.context import Cell, DataTable, Section, format_number
from workbench.report.style import colour

if TYPE_CHECKING:
    import pyarrow as pa
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "EFFECT_POINTS",
    "EFFECT_RANGE",
    "MAX_APPROACH_TERRAINS",
    "DependencyInputs",
    "DependencyTables",
    "approach_figure",
    "choose_approach_runs",
    "dependency_tables",
    "effect_figure",
]

EFFECT_POINTS: Final = 41
"""Points of each effect curve."""
EFFECT_RANGE: Final = (5.0, 95.0)
"""Percentiles of the training frames each feature is swept between."""
MAX_APPROACH_TERRAINS: Final = 4
"""Terrains (columns of the approach figure) drawn at most, each with a moved and a held run."""

_KINDS: Final = ("moved", "held")
_APPROACH_KEYS: Final = ("run_id", "name", "terrain", "rock", "outcome", "held", "topic", "frame_index",
                         "t_s")
_FEATURE_LABELS: Final[Mapping[str, str]] = {
    "cx": "cx, ahead (m)",
    "cy": "cy, to the left (m)",
    "cz": "cz, height (m)",
    "volume_m3": "volume V (m³)",
    "shape_score": "shape score",
    "theta_rad": "slope θ (rad)",
    "slope_rad": "slope (rad)",
}


@dataclass(frozen=True)
class DependencyInputs:
    """What the effects and approach are computed from: ``frames``, the model's dataset table
    (:func:`~workbench.analysis.build_dataset`) on the selected runs and the model's training runs in
    the store; ``selected``: the selected run ids (the approach runs are chosen among them);
    ``names``: run id -> bag name (the approach panels' titles)."""

    frames: pa.Table
    selected: tuple[str, ...]
    names: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class DependencyTables:
    """The tables of the effects and the approach, and the sentences of the caption about them."""

    tables: tuple[DataTable, ...]
    caption: str
    notes: tuple[str, ...] = ()


def _column(frames: pa.Table, name: str) -> list[Any]:
    return frames.column(name).to_pylist() if name in frames.column_names else [None] * frames.num_rows


def _held(outcome: object) -> bool:
    """A rock that held (its f_max is a lower bound of the force it needs), as the fit counts it."""
    return outcome == "not_moved"


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def dependency_tables(model: PushabilityModel, inputs: DependencyInputs, delta_n: float) -> DependencyTables:
    """The effect curves of each of the model's features and the predictions along the approach of
    the runs :func:`choose_approach_runs` picks among the selected ones (``delta_n``: the force limit,
    for P(pushable))."""
    frames = inputs.frames
    features = tuple(model.features)
    if frames.num_rows == 0:
        return DependencyTables((), "", ("No frame of the selected runs is in the model's dataset: no "
                                         "effect curves and no approach.",))
    x = feature_matrix(frames, features)
    runs = np.asarray(frames.column("run_id").to_pylist(), dtype=object)
    finite = np.asarray(np.isfinite(x).all(axis=1), dtype=bool)
    trained = np.asarray(finite & np.isin(runs, np.asarray(list(model.run_ids), dtype=object)), dtype=bool)
    from_training = bool(trained.any())
    use = trained if from_training else finite
    if not use.any():
        return DependencyTables((), "", ("No frame of the model's dataset has every feature finite: no "
                                         "effect curves and no approach.",))
    n_runs = len(set(runs[use].tolist()))
    effects, reference = _effects(model, x[use], n_runs)
    run_rows = _run_points(frames, x, use, features)
    chosen = choose_approach_runs(_run_summaries(frames, set(inputs.selected)))
    approach = _approach(model, frames, x, chosen, inputs.names, delta_n)
    source = (f"the model's {n_runs} training runs in this store ({int(use.sum())} frames)" if from_training
              else f"the {n_runs} selected runs ({int(use.sum())} frames; none of the model's training runs "
                   "is in this store)")
    lo, hi = (format_number(p) for p in EFFECT_RANGE)
    d = format_number(delta_n)
    caption = (
        f" Effects: the predicted f_max as each feature sweeps its {lo}th to {hi}th percentile over "
        f"{source}, every other feature held at its median (dotted); line: the predictive mean, band: "
        "its 95 % predictive interval (the spread of a new frame's f_max); points: each run's f_max at "
        "the median of the feature over its frames, with a line across their 10th to 90th percentile "
        "(open triangles: rocks that held, whose f_max is a lower bound); dashed: the force limit "
        f"δ = {d} N; Δ in each axis label: the change of the prediction across the range. Each curve "
        "is a slice through the medians: with collinear features it shows what the model does there, "
        "not a cause."
        + (" Approach: the prediction ± 95 % frame by frame (time from the run's first frame) for "
           f"{len(chosen)} selected runs, on each terrain the rock that moved and the rock that held "
           "whose f_max is the median of their kind there; solid: the run's measured f_max, dashed in "
           "colour: a held rock's lower bound (the prediction agrees with it at or above the line), "
           f"dashed black: δ = {d} N." if chosen else
           " Approach: no selected run is in the model's dataset.")
    )
    feature_columns = [f for f in features if f not in _APPROACH_KEYS]
    tables = (
        DataTable.from_records("effects", ("feature", "value", "f_pred_n", "f_std_n", "lo95_n", "hi95_n"),
                               effects),
        DataTable.from_records("effect_reference", ("feature", "p05", "median", "p95", "effect_n",
                                                    "slope_n_per_unit", "n_frames", "n_runs"), reference),
        DataTable.from_records("effect_runs", ("run_id", "terrain", "rock", "outcome", "held", "f_max_n",
                                               "feature", "median", "p10", "p90"), run_rows),
        DataTable.from_records("approach", (*_APPROACH_KEYS, *feature_columns, "f_pred_n", "f_std_n",
                                            "lo95_n", "hi95_n", "p_pushable", "f_max_n"), approach),
    )
    return DependencyTables(tables, caption)


def _effects(model: PushabilityModel, x: np.ndarray,
             n_runs: int) -> tuple[list[dict[str, Cell]], list[dict[str, Cell]]]:
    """The effect curve rows of each feature over the reference frames ``x`` (n, d) of ``n_runs``
    runs and each feature's reference values (its percentiles, the change of the prediction over the
    range)."""
    lo, med, hi = np.percentile(x, [EFFECT_RANGE[0], 50.0, EFFECT_RANGE[1]], axis=0)
    effects: list[dict[str, Cell]] = []
    reference: list[dict[str, Cell]] = []
    for j, name in enumerate(model.features):
        grid = np.linspace(lo[j], hi[j], EFFECT_POINTS)
        sweep = np.tile(med, (EFFECT_POINTS, 1))
        sweep[:, j] = grid
        mean, std = model.predict(sweep)
        effects += [{"feature": name, "value": float(v), "f_pred_n": float(m), "f_std_n": float(s),
                     "lo95_n": float(m - Z95 * s), "hi95_n": float(m + Z95 * s)}
                    for v, m, s in zip(grid, mean, std, strict=True)]
        change = float(mean[-1] - mean[0])
        width = float(hi[j] - lo[j])
        reference.append({"feature": name, "p05": float(lo[j]), "median": float(med[j]), "p95": float(hi[j]),
                          "effect_n": change, "slope_n_per_unit": change / width if width > 0 else None,
                          "n_frames": int(x.shape[0]), "n_runs": n_runs})
    return effects, reference


def _run_points(frames: pa.Table, x: np.ndarray, use: np.ndarray,
                features: Sequence[str]) -> list[dict[str, Cell]]:
    """One row per run of the reference frames and feature: the run's labels and f_max, and the
    median and the 10th and 90th percentiles of the feature over the run's frames."""
    runs = _column(frames, "run_id")
    terrain, rock, outcome, f_max = (_column(frames, c) for c in ("terrain", "rock", "outcome", "f_max_n"))
    members: dict[str, list[int]] = {}
    for i in np.flatnonzero(use):
        members.setdefault(str(runs[i]), []).append(int(i))
    out: list[dict[str, Cell]] = []
    for j, name in enumerate(features):
        for run in sorted(members):
            idx = members[run]
            first = idx[0]
            p10, med, p90 = np.percentile(x[idx, j], [10.0, 50.0, 90.0])
            out.append({"run_id": run, "terrain": terrain[first], "rock": rock[first],
                        "outcome": outcome[first], "held": _held(outcome[first]), "f_max_n": f_max[first],
                        "feature": name, "median": float(med),
                        "p10": float(p10), "p90": float(p90)})
    return out


def _run_summaries(frames: pa.Table, selected: Collection[str]) -> list[dict[str, Any]]:
    """``run_id``, ``terrain``, ``outcome``, ``f_max_n`` of each selected run of ``frames``."""
    found: dict[str, dict[str, Any]] = {}
    for r in frames.select(["run_id", "terrain", "outcome", "f_max_n"]).to_pylist():
        if r["run_id"] in selected:
            found.setdefault(str(r["run_id"]), r)
    return list(found.values())


def choose_approach_runs(runs: Sequence[Mapping[str, Any]],
                         max_terrains: int = MAX_APPROACH_TERRAINS) -> list[str]:
    """The runs whose approach is drawn: on each terrain (by name, unlabelled last; at most
    ``max_terrains``) a run whose rock moved and one whose rock held, each the run whose f_max is the
    (lower) median of its kind on that terrain (ties by run id). ``runs``: ``run_id``, ``terrain``,
    ``outcome`` (``not_moved``: held; anything else counts as moved, as in the fit), ``f_max_n``."""
    groups: dict[tuple[Any, str], list[Mapping[str, Any]]] = {}
    for r in runs:
        groups.setdefault((r.get("terrain"), "held" if _held(r.get("outcome")) else "moved"), []).append(r)
    terrains = sorted({r.get("terrain") for r in runs}, key=lambda t: (t is None, str(t)))[:max_terrains]

    def key(r: Mapping[str, Any]) -> tuple[float, str]:
        f = r.get("f_max_n")
        return (float(f) if isinstance(f, int | float) and math.isfinite(f) else math.inf, str(r["run_id"]))

    chosen = []
    for t in terrains:
        for kind in _KINDS:
            found = sorted(groups.get((t, kind), []), key=key)
            if found:
                chosen.append(str(found[(len(found) - 1) // 2]["run_id"]))
    return chosen


def _approach(model: PushabilityModel, frames: pa.Table, x: np.ndarray, chosen: Sequence[str],
              names: Mapping[str, str], delta_n: float) -> list[dict[str, Cell]]:
    """One row per frame of each chosen run (in the order of ``chosen``, frames by time), with the
    prediction where every feature of the frame is finite."""
    runs = _column(frames, "run_id")
    cols = {c: _column(frames, c) for c in ("terrain", "rock", "outcome", "topic", "frame_index", "stamp_ns",
                                            "f_max_n")}
    out: list[dict[str, Cell]] = []
    for run in chosen:
        idx = [i for i, r in enumerate(runs) if r == run]
        idx.sort(key=lambda i: (cols["stamp_ns"][i], str(cols["topic"][i]), cols["frame_index"][i]))
        xr = x[idx]
        ok = np.isfinite(xr).all(axis=1)
        mean = np.full(len(idx), math.nan)
        std = np.full(len(idx), math.nan)
        if ok.any():
            mean[ok], std[ok] = model.predict(xr[ok])
        p = p_pushable(mean, std, delta_n)
        t0 = min(int(cols["stamp_ns"][i]) for i in idx)
        for k, i in enumerate(idx):
            row: dict[str, Cell] = {
                "run_id": run, "name": names.get(run), "terrain": cols["terrain"][i], "rock": cols["rock"][i],
                "outcome": cols["outcome"][i], "held": _held(cols["outcome"][i]), "topic": cols["topic"][i],
                "frame_index": cols["frame_index"][i], "t_s": (int(cols["stamp_ns"][i]) - t0) / 1e9,
            }
            row.update({f: _finite(float(xr[k, j])) for j, f in enumerate(model.features)
                        if f not in _APPROACH_KEYS})
            m, s = float(mean[k]), float(std[k])
            row.update({"f_pred_n": _finite(m), "f_std_n": _finite(s), "lo95_n": _finite(m - Z95 * s),
                        "hi95_n": _finite(m + Z95 * s), "p_pushable": _finite(float(p[k])) if ok[k] else None,
                        "f_max_n": cols["f_max_n"][i]})
            out.append(row)
    return out


# ---------------------------------------------------------------------------------------- figures


def _new(width_in: float, height_in: float) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in))


def _f(v: object) -> float:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else math.nan


def _has(section: Section, name: str) -> bool:
    return any(t.name == name for t in section.tables)


def _delta(section: Section) -> float:
    found = section.facts.get("delta_n")
    return float(found) if isinstance(found, int | float) else 20.0


def _locator(n: int) -> Any:
    from matplotlib.ticker import MaxNLocator

    return MaxNLocator(n, steps=[1, 2, 2.5, 5, 10])


def effect_figure(section: Section) -> Figure | None:
    """One small panel per feature: the effect curve with its 95 % band, the runs' f_max at their
    median feature value, the median (dotted) and δ (dashed); None without the effect tables."""
    if not _has(section, "effects"):
        return None
    effects = section.table("effects").records()
    reference = section.table("effect_reference").records()
    points = section.table("effect_runs").records()
    delta = _delta(section)
    n = len(reference)
    cols = 3 if n <= 6 else 4
    rows = max(1, math.ceil(n / cols))
    fig = _new(9.6, min(6.6, 2.35 * rows + 1.1))
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for ax, ref in zip(axes, reference, strict=False):
        name = str(ref["feature"])
        curve = [r for r in effects if r["feature"] == name]
        v = np.array([_f(r["value"]) for r in curve])
        ax.fill_between(v, [_f(r["lo95_n"]) for r in curve], [_f(r["hi95_n"]) for r in curve],
                        color=colour(0), alpha=0.2, linewidth=0, label="95 % predictive band")
        ax.plot(v, [_f(r["f_pred_n"]) for r in curve], color=colour(0),
                label="predicted f_max (others at median)")
        _run_marks(ax, [p for p in points if p["feature"] == name])
        ax.axvline(_f(ref["median"]), color="#555555", linestyle=":", linewidth=1.0,
                   label="median (where the other panels hold it)")
        ax.axhline(delta, color="black", linestyle="--", linewidth=1.0,
                   label=f"force limit δ = {format_number(delta)} N")
        ax.xaxis.set_major_locator(_locator(4))
        ax.yaxis.set_major_locator(_locator(5))
        ax.set_xlabel(f"{_FEATURE_LABELS.get(name, name)}\nΔ {_signed(ref['effect_n'])} N over the range",
                      fontsize=9)
    for ax in axes[::cols]:
        ax.set_ylabel("f_max (N)")
    for ax in axes[n:]:
        ax.set_axis_off()
    if n:
        fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncols=3, fontsize=8)
    fig.suptitle("Effect of each feature on the predicted f_max (others at their medians), ± 95 %")
    return fig


def _run_marks(ax: Axes, points: Sequence[Mapping[str, Cell]]) -> None:
    """Each run's f_max at the median of the feature over its frames, a line across their 10th to
    90th percentiles; held rocks (lower bounds) as open triangles."""
    held = np.array([bool(p["held"]) for p in points], dtype=bool)
    y = np.array([_f(p["f_max_n"]) for p in points])
    med, lo, hi = (np.array([_f(p[c]) for p in points]) for c in ("median", "p10", "p90"))
    for mask, c in ((~held, colour(2)), (held, colour(1))):
        if mask.any():
            ax.hlines(y[mask], lo[mask], hi[mask], color=c, linewidth=0.8, alpha=0.45)
    ax.scatter(med[~held], y[~held], s=10, color=colour(2), alpha=0.85,
               label="run f_max (moved) at its median; line: its frames' 10–90 %")
    ax.scatter(med[held], y[held], s=16, marker="^", facecolors="none", edgecolors=colour(1), linewidths=0.8,
               label="run f_max (held: a lower bound)")


def _signed(v: object) -> str:
    f = _f(v)
    return "n/a" if not math.isfinite(f) else ("+" if f >= 0 else "−") + format_number(abs(f))


def approach_figure(section: Section) -> Figure | None:
    """The prediction ± 95 % frame by frame for each approach run: terrains in columns, the moved run
    above the held one; the measured f_max (dashed for a held rock's bound) and δ; None without
    approach rows."""
    if not _has(section, "approach") or not section.table("approach").n_rows:
        return None
    recs = section.table("approach").records()
    delta = _delta(section)
    terrains = list(dict.fromkeys(r["terrain"] for r in recs))
    present = {("held" if r["held"] else "moved", r["terrain"]) for r in recs}
    kinds = [k for k in _KINDS if any(k == kind for kind, _ in present)]
    fig = _new(3.2 * len(terrains) + 0.6, 2.4 * len(kinds) + 1.3)
    axes = np.atleast_2d(fig.subplots(len(kinds), len(terrains), squeeze=False))
    for (i, kind), (j, terrain) in ((a, b) for a in enumerate(kinds) for b in enumerate(terrains)):
        ax: Axes = axes[i, j]
        rr = [r for r in recs if r["terrain"] == terrain and ("held" if r["held"] else "moved") == kind]
        if (kind, terrain) not in present:
            ax.set_axis_off()
            ax.text(0.5, 0.5, f"no {kind} run\non this terrain", ha="center", va="center", fontsize=9,
                    transform=ax.transAxes, color="#555555")
            continue
        _approach_panel(ax, rr, kind, delta)
        if j == 0:
            ax.set_ylabel(f"{kind} rock:\nf_max (N)")
        if i == len(kinds) - 1 or (kinds[i + 1], terrain) not in present:
            ax.set_xlabel("time from the run's first frame (s)", fontsize=9)
    handles, labels = [], []
    for ax in axes.ravel():
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="outside lower center", ncols=3, fontsize=8)
    fig.suptitle("Predicted f_max ± 95 % frame by frame along the approach")
    return fig


def _approach_panel(ax: Axes, rows: Sequence[Mapping[str, Cell]], kind: str, delta: float) -> None:
    t = np.array([_f(r["t_s"]) for r in rows])
    m = np.array([_f(r["f_pred_n"]) for r in rows])
    ax.fill_between(t, [_f(r["lo95_n"]) for r in rows], [_f(r["hi95_n"]) for r in rows], color=colour(0),
                    alpha=0.2, linewidth=0, label="95 % predictive band")
    ax.plot(t, m, ".-", color=colour(0), markersize=4, label="predicted f_max per frame")
    f = _f(rows[0]["f_max_n"])
    if math.isfinite(f):
        if kind == "held":
            ax.axhline(f, color=colour(5), linestyle="--", linewidth=1.4,
                       label="measured f_max of a held rock (lower bound)")
        else:
            ax.axhline(f, color=colour(5), linewidth=1.4, label="measured f_max (rock moved)")
    ax.axhline(delta, color="black", linestyle="--", linewidth=1.0,
               label=f"force limit δ = {format_number(delta)} N")
    ax.xaxis.set_major_locator(_locator(5))
    ax.yaxis.set_major_locator(_locator(5))
    name = rows[0]["name"] or str(rows[0]["run_id"])[:12]
    ax.set_title(f"{name}\n{rows[0]['terrain'] or '(unset)'} · {rows[0]['rock'] or '(unset)'}, f_max "
                 f"{format_number(f)} N", fontsize=8)
