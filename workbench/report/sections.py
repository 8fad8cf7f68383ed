"""Report sections computed from the tables the app hands in: the campaign summary, force by terrain
and rock, the dependency graph, the slope and volume estimates and the VPP classes.

Each function takes rows as the app's queries return them (dicts of plain values, one per row, in
the query's order) and returns a :class:`~workbench.report.Section`; when its data is missing the
section says why in ``missing``. Nothing here reads the store: the traces and replay sections are in
:mod:`workbench.report.traces`, the model quality in :mod:`workbench.report.quality`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, Final

import numpy as np

from workbench.analysis import VIF_COLLINEAR, PushabilityModel
from workbench.report.context import DataTable, Section, format_number
from workbench.report.dependency import DependencyInputs, dependency_tables

__all__ = [
    "NO_FEATURES",
    "NO_LABELS",
    "NO_MODEL",
    "NO_PUSH",
    "Rows",
    "campaign_section",
    "dependency_section",
    "empty_section",
    "failed_section",
    "force_section",
    "running_tables",
    "sample_std",
    "slope_section",
    "volume_bias",
    "volume_section",
    "vpp_section",
]

Rows = Sequence[Mapping[str, Any]]
"""Query results: one mapping of column name -> plain value per row."""

NO_LABELS: Final = "no labels: run `workbench label` (or import a label file) to set terrain and rock"
NO_PUSH: Final = (
    "no push events: run `workbench push-events` (or `workbench fit`, which computes them) "
    "to measure each run's f_max"
)
NO_MODEL: Final = ("no model in the store: fit one with `workbench fit` (or pass --model FILE or a model id "
                   "from `workbench models`)")
NO_FEATURES: Final = "no obstacle features: ingest the bags with features on (not --no-features)"


def empty_section(key: str) -> Section:
    """Section ``key`` of a report with no run selected."""
    return Section(
        key,
        "Nothing selected: 0 runs.",
        missing="no runs selected: ingest bags with `workbench ingest`, or widen --runs / --where",
    )


def failed_section(key: str, err: BaseException) -> Section:
    """Section ``key`` when computing it raised ``err``."""
    return Section(
        key,
        "This section could not be computed.",
        missing=f"could not compute this section ({type(err).__name__}: {err})",
    )


def sample_std(values: Sequence[float]) -> float:
    """Sample standard deviation (n - 1); NaN for fewer than two values."""
    return float(np.std(values, ddof=1)) if len(values) > 1 else math.nan


def campaign_section(
    by_terrain_rock: Rows, label_status: Rows, health: Rows, feature_configs: Rows, features_hash: str | None
) -> Section:
    """Runs and frames per terrain and rock, label coverage, ingestion health and feature configs.

    ``by_terrain_rock``: ``terrain``, ``rock``, ``n_runs``, ``n_frames``; ``label_status``:
    ``status`` (``labelled``, ``unlabelled``, ``invalid``), ``n_runs``; ``health``: ``health``,
    ``n_runs``, ``n_messages_read``, ``n_messages_announced``, ``n_runs_announcing``;
    ``feature_configs``: ``features_config_hash``, ``n_runs``."""
    counts = {r["status"]: r["n_runs"] for r in label_status}
    coverage = [{"status": s, "n_runs": int(counts.get(s, 0))} for s in ("labelled", "unlabelled", "invalid")]
    n_runs = sum(int(r["n_runs"]) for r in by_terrain_rock)
    n_frames = sum(int(r["n_frames"] or 0) for r in by_terrain_rock)
    damaged = sum(int(r["n_runs"]) for r in health if r["health"] == "damaged")
    read = sum(int(r["n_messages_read"] or 0) for r in health)
    announced = sum(int(r["n_messages_announced"] or 0) for r in health)
    caption = (
        f"{n_runs} runs and {n_frames} point-cloud frames (sum of runs.n_frames). Labels: "
        f"{coverage[0]['n_runs']} labelled, {coverage[1]['n_runs']} unlabelled, "
        f"{coverage[2]['n_runs']} "
        f"invalid. Ingestion: {damaged} damaged file(s); {read} messages read vs {announced} "
        f"announced "
        "(by the runs whose bag announces a count). Feature config in use: "
        f"{features_hash or 'none'}."
    )
    return Section(
        "campaign",
        caption,
        (
            DataTable.from_records(
                "runs_by_terrain_rock", ("terrain", "rock", "n_runs", "n_frames"), by_terrain_rock
            ),
            DataTable.from_records("label_coverage", ("status", "n_runs"), coverage),
            DataTable.from_records(
                "ingestion_health",
                ("health", "n_runs", "n_messages_read", "n_messages_announced", "n_runs_announcing"),
                health,
            ),
            DataTable.from_records("feature_configs", ("features_config_hash", "n_runs"), feature_configs),
        ),
        facts={"n_damaged": damaged, "n_messages_read": read, "n_messages_announced": announced},
    )


def force_section(
    run_f_max: Rows, has_labels: bool, run_frames: Mapping[str, int | None], push_hash: str | None,
    delta_n: float,
) -> Section:
    """Mean and sample std of the runs' f_max per terrain and rock, and how many of them held.

    ``run_f_max``: one row per run with push events (``run_id``, ``terrain``, ``rock``, ``valid``,
    ``f_max_n``: the max of its push events in the labelled window; optional ``name``: its bag name,
    ``outcome``: its outcome label, ``not_moved`` for a rock that held); ``has_labels``: whether any
    selected run has a label; ``run_frames``: run id -> ``runs.n_frames``."""
    if not run_f_max:
        return Section("force", "Run f_max by terrain and rock.", missing=NO_PUSH)
    if not has_labels:
        return Section(
            "force", f"{len(run_f_max)} runs have push events but none has a label.", missing=NO_LABELS
        )
    used = [r for r in run_f_max if r["valid"] and r["terrain"] is not None and r["rock"] is not None]
    if not used:
        return Section(
            "force",
            f"{len(run_f_max)} runs have push events.",
            missing="no valid run with both terrain and rock labels: run `workbench label`",
        )
    groups: dict[tuple[str, str], list[Mapping[str, Any]]] = {}
    for r in used:
        groups.setdefault((r["terrain"], r["rock"]), []).append(r)
    stats: list[dict[str, Any]] = []
    for (t, k), rr in sorted(groups.items()):
        v = [float(r["f_max_n"]) for r in rr]
        stats.append(
            {
                "terrain": t,
                "rock": k,
                "n_runs": len(v),
                "n_held": sum(r.get("outcome") == "not_moved" for r in rr),
                "mean_f_max_n": float(np.mean(v)),
                "std_f_max_n": sample_std(v),
            }
        )
    n_frames = sum(int(run_frames.get(r["run_id"]) or 0) for r in used)
    caption = (
        f"Mean and sample standard deviation (n−1; blank for a single run) of each run's peak push "
        f"force f_max (max of its push events, push config {push_hash}) over {len(used)} valid "
        f"labelled runs ({n_frames} frames) in {len(stats)} terrain × rock groups; error bars ±1 std, "
        f"above each bar: runs, and how many held (outcome not_moved). "
        f"{len(run_f_max) - len(used)} run(s) with push events but no valid terrain and rock label are "
        f"left out. " + _force_limit_note(used, delta_n)
    )
    columns = ("run_id", "name", "terrain", "rock", "valid", "outcome", "f_max_n")
    return Section(
        "force",
        caption,
        (
            DataTable.from_records(
                "force_by_terrain_rock",
                ("terrain", "rock", "n_runs", "n_held", "mean_f_max_n", "std_f_max_n"),
                stats,
            ),
            DataTable.from_records("run_f_max", columns, run_f_max),
        ),
        facts={"delta_n": delta_n},
    )


def _force_limit_note(used: Rows, delta_n: float) -> str:
    """What the dashed force limit is and how a run's f_max comes to lie above it."""
    d = format_number(delta_n)
    above = [r for r in used if float(r["f_max_n"]) > delta_n]
    note = (
        f"Dashed line: the force limit δ = {d} N, the arm's limit on the force along the push "
        f"direction (the simulator's arm caps its push actuator there); a rock that needs more is "
        f"not moved (outcome not_moved: it held) and is not pushable. f_max is the peak magnitude "
        f"|F| of the whole tared force vector: besides the push force, capped at δ, it holds the "
        f"sideways and vertical force between the tool and the rock's surface, which the arm does "
        f"not limit; so a push stopped at the limit can read above δ. For a rock that held, f_max "
        f"is a lower bound of the force it needs."
    )
    if not above:
        return note + f" No run's f_max is above δ = {d} N."
    held = sum(r.get("outcome") == "not_moved" for r in above)
    known = sum(r.get("outcome") in ("moved", "not_moved") for r in above)
    top = max(float(r["f_max_n"]) for r in above)
    counts = (
        f" {len(above)} of {len(used)} runs read above δ (up to {format_number(top)} N); "
        + (f"{held} of them held." if known == len(above) else
           f"{held} of them held, {len(above) - known} without an outcome label.")
    )
    return note + counts


def dependency_section(
    model: PushabilityModel | None,
    model_problem: str | None = None,
    inputs: DependencyInputs | None = None,
    *,
    delta_n: float | None = None,
    inputs_problem: str | None = None,
) -> Section:
    """The model's linear coefficients, the effect of each feature on the predicted f_max and the
    prediction along the approach of a few runs (see :mod:`workbench.report.dependency`).

    ``model_problem``: why the model file could not be used; ``inputs``: the model's dataset rebuilt
    on the selected runs and its training runs (None: no effects or approach; ``inputs_problem``:
    why); ``delta_n``: the force limit (None: the model's). A model without linear coefficients
    (the Gaussian process) has effects and an approach but no coefficient table."""
    if model is None:
        return Section("dependency", "Model coefficients.", missing=model_problem or NO_MODEL)
    delta = model.delta_n if delta_n is None else delta_n
    coefs: Mapping[str, Mapping[str, Any]] = model.metrics.get("coefficients") or {}
    dep = dependency_tables(model, inputs, delta) if inputs is not None else None
    notes = list(dep.notes) if dep is not None else []
    if inputs is None:
        notes.append("No effect curves and no approach: "
                     + (inputs_problem or "the model's dataset was not handed in") + ".")
    if not coefs and (dep is None or not dep.tables):
        return Section(
            "dependency",
            f"Model {model.model_id} ({model.estimator}).",
            missing=f"the model ({model.estimator}) has no linear coefficients and "
            + (inputs_problem or "its dataset could not be rebuilt on the selected runs"),
            notes=tuple(notes),
        )
    m = model.metrics
    tables: list[DataTable] = []
    if coefs:
        rows = [
            {"feature": name,
             **{k: c.get(k) for k in ("coef", "std", "coef_original", "std_original", "vif")}}
            for name, c in coefs.items()
        ]
        for r in rows:
            vif = r.get("vif")
            r["collinear"] = isinstance(vif, float) and vif > VIF_COLLINEAR
        collinear = [str(r["feature"]) for r in rows if r["collinear"]]
        caption = (
            f"Coefficients of model {model.model_id} ({model.estimator}), fitted on "
            f"{m.get('n_runs', len(model.run_ids))} runs and {m.get('n_rows', '?')} frames: "
            "standardised (N per standard deviation of the feature) with ±1 posterior standard "
            f"deviation. Intercept {format_number(m.get('intercept_n'))} N. Original-unit coefficients "
            "are in the CSV."
            + (
                f" Hatched bars: collinear features (variance inflation factor > {VIF_COLLINEAR:.0f}: "
                f"{', '.join(collinear)}); the model's predictions stand, but how the effect is shared "
                "among them, and so each one's sign, is not determined by the data."
                if collinear else ""
            )
        )
        tables.append(DataTable.from_records(
            "coefficients", ("feature", "coef", "std", "coef_original", "std_original", "vif", "collinear"),
            rows,
        ))
    else:
        caption = (f"Model {model.model_id} ({model.estimator}), fitted on "
                   f"{m.get('n_runs', len(model.run_ids))} runs, has no linear coefficients: its effect "
                   "curves are slices of its prediction surface.")
    if dep is not None:
        caption += dep.caption
        tables += dep.tables
    return Section("dependency", caption, tuple(tables), notes=tuple(notes), facts={"delta_n": delta})


def running_tables(
    rows: Rows, key: str, value: str, unit: str, order: Sequence[str] | None = None
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Per group (``grp`` of ``rows``; ``order``: the groups in order, else sorted) the running mean
    and sample std of ``value`` over the rows in their order, and each group's summary; the tables'
    columns are named ``key``, ``value`` and ``*_{unit}``."""
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault(r["grp"], []).append(r)
    names = list(order) if order is not None else sorted(groups)
    running, summary = [], []
    for g in names:
        rr = groups[g]
        v = np.array([math.nan if r["value"] is None else float(r["value"]) for r in rr])
        finite = np.isfinite(v)
        vz = np.where(finite, v, 0.0)
        n = np.cumsum(finite)
        s1, s2 = np.cumsum(vz), np.cumsum(vz * vz)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = s1 / n
            var = (s2 - s1 * s1 / n) / (n - 1)
        std = np.sqrt(np.clip(var, 0.0, None))
        for i, r in enumerate(rr):
            running.append(
                {
                    key: g,
                    "k": i,
                    "run_id": r["run_id"],
                    "frame_index": r["frame_index"],
                    value: float(v[i]),
                    f"running_mean_{unit}": float(mean[i]),
                    f"running_std_{unit}": float(std[i]) if n[i] > 1 else math.nan,
                }
            )
        good = v[finite]
        summary.append(
            {
                key: g,
                "n_runs": len({r["run_id"] for r in rr}),
                "n_frames": len(rr),
                f"mean_{unit}": float(np.mean(good)) if good.size else math.nan,
                f"std_{unit}": sample_std(good.tolist()),
            }
        )
    return running, summary


def slope_section(targets: Rows, has_labels: bool, features_hash: str | None) -> Section:
    """θ of the target obstacle per terrain label. ``targets``: one row per frame of a valid run
    with a terrain label (``run_id``, ``frame_index``, ``value``: θ in rad, ``grp``: the terrain), in
    run order; ``features_hash`` None: no feature config in use."""
    if features_hash is None:
        return Section("slope", "θ by terrain.", missing=NO_FEATURES)
    if not targets:
        return Section(
            "slope",
            "θ by terrain.",
            missing=NO_LABELS
            if not has_labels
            else "no valid run with a terrain label has a target obstacle",
        )
    running, summary = running_tables(targets, "terrain", "theta_rad", "rad")
    n_runs = len({r["run_id"] for r in targets})
    caption = (
        f"Surface angle θ of the target obstacle's ground (feature config {features_hash}) over "
        f"{len(targets)} frames of {n_runs} valid runs, per terrain label; frames in run order (run "
        f"start, "
        "frame index); line: running mean, band: running sample std; dashed: π/2 expected on flat "
        "ground."
    )
    return Section(
        "slope",
        caption,
        (
            DataTable.from_records(
                "theta_summary", ("terrain", "n_runs", "n_frames", "mean_rad", "std_rad"), summary
            ),
            DataTable.from_records(
                "theta_running",
                ("terrain", "k", "run_id", "frame_index", "theta_rad", "running_mean_rad", "running_std_rad"),
                running,
            ),
        ),
    )


def volume_section(
    targets: Rows, has_labels: bool, features_hash: str | None,
    true_volumes: Mapping[str, float] | None = None,
) -> Section:
    """Estimated volume of the target obstacle per rock label. ``targets``: as
    :func:`slope_section`'s, ``value`` the volume in m³ and ``grp`` the rock; ``true_volumes``: rock
    label -> its true volume (m³) where known (the simulator's truth). Rocks with a true volume come
    first, smallest first, then the others by name: never by their own estimate."""
    if features_hash is None:
        return Section("volume", "V by rock.", missing=NO_FEATURES)
    if not targets:
        return Section(
            "volume",
            "V by rock.",
            missing=NO_LABELS
            if not has_labels
            else "no valid run with a rock label has a target obstacle",
        )
    truth = {str(k): float(v) for k, v in (true_volumes or {}).items() if v is not None and math.isfinite(v)}
    rocks = sorted({str(r["grp"]) for r in targets})
    order = sorted(rocks, key=lambda k: (k not in truth, truth.get(k, 0.0), k))
    running, summary = running_tables(targets, "rock", "volume_m3", "m3", order)
    for s in summary:
        s["true_m3"] = truth.get(str(s["rock"]))
    n_runs = len({r["run_id"] for r in targets})
    n_known = sum(k in truth for k in rocks)
    n_nonpositive = sum(1 for r in targets if r["value"] is not None and float(r["value"]) <= 0)
    if n_known == len(rocks):
        ordered = ("rocks ordered by their true volume (the simulator's truth, dashed line in the "
                   "rock's colour), smallest first")
    elif n_known:
        ordered = (f"the {n_known} rocks with a true volume (the simulator's truth, dashed line) "
                   "first, smallest first, then the others by name")
    else:
        ordered = "no true rock size is known (no simulator truth), so rocks are ordered by name"
    caption = (
        f"Estimated volume V of the target obstacle over {len(targets)} frames of {n_runs} valid "
        f"runs, per rock label, on a log axis (the rocks differ by orders of magnitude); frames in "
        f"run order; line: running mean, band: running sample std; {ordered}."
        + (f" {n_nonpositive} frame(s) with V ≤ 0 cannot be drawn on the log axis (they are in the "
           "CSV)." if n_nonpositive else "")
    )
    bias = volume_bias(targets, truth)
    if bias:
        caption += " " + _bias_note(bias)
    tables = [
        DataTable.from_records(
            "volume_summary", ("rock", "n_runs", "n_frames", "mean_m3", "std_m3", "true_m3"), summary
        ),
        DataTable.from_records(
            "volume_running",
            ("rock", "k", "run_id", "frame_index", "volume_m3", "running_mean_m3", "running_std_m3"),
            running,
        ),
    ]
    if bias:
        tables.insert(1, DataTable.from_records("volume_bias", _BIAS_COLUMNS, bias))
    return Section("volume", caption, tuple(tables),
                   facts={"max_ratio": max((float(r["ratio"]) for r in bias), default=None)})


ELLIPSOID_BOX_FILL: Final = math.pi / 6
"""The share of its bounding box an ellipsoid fills (about 0.52)."""
_BIAS_COLUMNS: Final = ("rock", "n_runs", "n_frames", "median_m3", "true_m3", "ratio", "run_ratio_min",
                        "run_ratio_max")


def volume_bias(targets: Rows, true_volumes: Mapping[str, float]) -> list[dict[str, Any]]:
    """Per rock with a true volume: the median perceived (box) volume over its frames against the true
    volume (``ratio``, 1 = exact) and the smallest and largest ratio of one run's median, smallest
    rock first. ``targets``: as :func:`volume_section`'s; ``true_volumes``: rock -> m³."""
    groups: dict[str, dict[str, list[float]]] = {}
    for r in targets:
        v = r["value"]
        if v is None or not math.isfinite(float(v)) or str(r["grp"]) not in true_volumes:
            continue
        groups.setdefault(str(r["grp"]), {}).setdefault(str(r["run_id"]), []).append(float(v))
    out = []
    for rock in sorted(groups, key=lambda k: (true_volumes[k], k)):
        true = float(true_volumes[rock])
        if not true > 0:
            continue
        values = [v for vv in groups[rock].values() for v in vv]
        per_run = [float(np.median(vv)) / true for vv in groups[rock].values()]
        median = float(np.median(values))
        out.append({"rock": rock, "n_runs": len(per_run), "n_frames": len(values), "median_m3": median,
                    "true_m3": true, "ratio": median / true, "run_ratio_min": min(per_run),
                    "run_ratio_max": max(per_run)})
    return out


def _bias_note(bias: Rows) -> str:
    """The volume bias in a sentence, with why a box overstates a rock."""
    ratios = [float(r["ratio"]) for r in bias]
    largest = bias[-1]
    return (
        f"Against the simulator's truth (table volume_bias) the median box volume is "
        f"{format_number(min(ratios))} to {format_number(max(ratios))} times the true volume; "
        f"the largest rock ({largest['rock']}) reads {format_number(float(largest['ratio']))} times its "
        f"volume. The perceived volume is that of the obstacle's axis-aligned bounding box (dx · dy · dz), "
        f"which a rock does not fill: an ellipsoid fills π/6 ≈ {ELLIPSOID_BOX_FILL:.2f} of its box, so its "
        f"box reads {1 / ELLIPSOID_BOX_FILL:.2f} times its volume, and a rock turned against the robot's "
        "axes fills less; a rock seen only from the front, or with points lost to the ground, reads "
        "smaller. The VPP's capability constant assumes such a fill ([features.robot] box_fill_ratio)."
    )


_VPP_AGREES: Final = {("S", "not_moved"), ("P", "moved"), ("O", "moved")}
"""VPP class and true outcome pairs that agree: static with a rock that held, pushable and override
with one that moved."""
_OUTCOME_SOURCES: Final = {"labels": "the outcome labels", "truth": "the simulator's truth sidecars",
                           "push_guess": "the push detector's guess"}


def vpp_section(
    counts: Rows, per_run: Rows, runs: Rows, features_hash: str | None, delta_n: float
) -> Section:
    """VPP classes of the target obstacle per terrain and rock, and their agreement with each valid
    run's true outcome (did the push move the rock).

    ``counts``: ``terrain``, ``rock``, ``S``, ``P``, ``O`` (frames per class), ``n_runs``;
    ``per_run``: ``run_id``, ``vpp_class``, ``n`` (frames); ``runs``: one row per run with
    ``run_id``, ``valid``, ``outcome`` (``moved``, ``not_moved``, else unknown) and optionally
    ``outcome_source`` (``labels``, ``truth``, ``push_guess``; taken as ``labels`` when missing),
    ``label_author``, ``terrain`` and ``rock`` (as :func:`~workbench.app.reportdata.run_outcomes`
    returns them). A frame classed P or O whose rock held is a false pushable, one classed S whose
    rock moved a false static. ``delta_n``: the force limit (named in the caption)."""
    if features_hash is None:
        return Section("vpp", "VPP classes.", missing=NO_FEATURES)
    if not counts:
        return Section("vpp", "VPP classes.", missing="no target obstacle in the selected runs")
    by_run = {r["run_id"]: r for r in runs if r.get("valid", True)}

    def outcome(run: Mapping[str, Any]) -> str:
        o = run.get("outcome")
        return str(o) if o in ("moved", "not_moved") else "unknown"

    agree: dict[tuple[str, str], int] = {}
    errors: dict[tuple[str, str], dict[str, Any]] = {}
    for r in per_run:
        run = by_run.get(r["run_id"])
        if run is None:
            continue
        key = (str(r["vpp_class"]), outcome(run))
        agree[key] = agree.get(key, 0) + int(r["n"])
        grp = errors.setdefault((str(run.get("terrain") or "(unset)"), str(run.get("rock") or "(unset)")),
                                {"runs": set(), "held": set(), "false_pushable_frames": 0,
                                 "false_static_frames": 0, "unknown_frames": 0})
        grp["runs"].add(r["run_id"])
        if key[1] == "not_moved":
            grp["held"].add(r["run_id"])
        if key[1] == "unknown":
            grp["unknown_frames"] += int(r["n"])
        elif key not in _VPP_AGREES:
            grp["false_pushable_frames" if key[0] != "S" else "false_static_frames"] += int(r["n"])
    outcomes = ["moved", "not_moved"] + (["unknown"] if any(k[1] == "unknown" for k in agree) else [])
    agree_rows = [
        {"vpp_class": c, "outcome": o, "n_frames": agree.get((c, o), 0),
         "agrees": None if o == "unknown" else (c, o) in _VPP_AGREES}
        for c in ("S", "P", "O")
        for o in outcomes
    ]
    error_rows = [
        {"terrain": t, "rock": k, "n_runs": len(g["runs"]), "n_held": len(g["held"]),
         "false_pushable_frames": g["false_pushable_frames"], "false_static_frames": g["false_static_frames"],
         "unknown_frames": g["unknown_frames"]}
        for (t, k), g in sorted(errors.items())
    ]
    total = sum(n for (c, o), n in agree.items() if o != "unknown")
    good = sum(n for key, n in agree.items() if key in _VPP_AGREES)
    false_p = sum(r["false_pushable_frames"] for r in error_rows)
    false_s = sum(r["false_static_frames"] for r in error_rows)
    n_frames = sum(int(r["S"]) + int(r["P"]) + int(r["O"]) for r in counts)
    share = f"{good / total:.1%}" if total else "n/a (no valid run with a known outcome)"
    used = [by_run[run] for run in {r["run_id"] for r in per_run} if run in by_run]
    caption = (
        f"VPP class of the target obstacle in {n_frames} frames of "
        f"{sum(int(r['n_runs']) for r in counts)} runs "
        f"(feature config {features_hash}), per terrain and rock label, and its agreement with the "
        f"true outcome of the run (did the push move the rock; {_outcome_sources(used)}): {share} of "
        f"the {total} frames of valid runs with a known outcome agree (S with a rock that held, P and "
        f"O with one that moved). False pushable (P or O, the rock held): {false_p} frames"
        + _worst(error_rows, "false_pushable_frames")
        + f"; false static (S, the rock moved): {false_s} frames" + _worst(error_rows, "false_static_frames")
        + f". The force limit δ = {format_number(delta_n)} N decides only through the outcome: a rock that "
        "needs more than the arm's limit holds."
    )
    return Section(
        "vpp",
        caption,
        (
            DataTable.from_records("vpp_counts", ("terrain", "rock", "n_runs", "S", "P", "O"), counts),
            DataTable.from_records("vpp_agreement", ("vpp_class", "outcome", "n_frames", "agrees"),
                                   agree_rows),
            DataTable.from_records(
                "vpp_errors",
                ("terrain", "rock", "n_runs", "n_held", "false_pushable_frames", "false_static_frames",
                 "unknown_frames"),
                error_rows,
            ),
        ),
        facts={"agreement": good / total if total else None, "n_false_pushable": false_p,
               "n_false_static": false_s},
    )


def _outcome_sources(runs: Rows) -> str:
    """Where the runs' outcomes came from, in words (how many runs from each source)."""
    counts: dict[str, int] = {}
    authors: set[str] = set()
    for r in runs:
        if r.get("outcome") not in ("moved", "not_moved"):
            counts["none"] = counts.get("none", 0) + 1
            continue
        source = str(r.get("outcome_source") or "labels")
        counts[source] = counts.get(source, 0) + 1
        if source == "labels" and r.get("label_author"):
            authors.add(str(r["label_author"]))
    parts = []
    for source, words in _OUTCOME_SOURCES.items():
        if counts.get(source):
            by = (f", set by {', '.join(sorted(authors))}" if source == "labels" and authors else "")
            if by and authors == {"workbench-sim"}:
                by += " (the demo imports them from the simulator's truth)"
            parts.append(f"{words} for {counts[source]} run(s){by}")
    if counts.get("none"):
        parts.append(f"no outcome for {counts['none']} run(s)")
    return "outcome from " + ("; ".join(parts) if parts else "no run")


def _worst(rows: Rows, column: str) -> str:
    """`` (most in <terrain> · <rock>: n)`` for the group with the most of ``column``, else nothing."""
    top = max(rows, key=lambda r: int(r[column]), default=None)
    if top is None or not int(top[column]):
        return ""
    return f" (most in {top['terrain']} · {top['rock']}: {top[column]})"
