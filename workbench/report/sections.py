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


def dependency_section(model: PushabilityModel | None, model_problem: str | None = None) -> Section:
    """The model file's linear coefficients (``model_problem``: why the model file could not be used)."""
    if model is None:
        return Section("dependency", "Model coefficients.", missing=model_problem or NO_MODEL)
    coefs: Mapping[str, Mapping[str, Any]] = model.metrics.get("coefficients") or {}
    if not coefs:
        return Section(
            "dependency",
            f"Model {model.model_id} ({model.estimator}).",
            missing=f"the model ({model.estimator}) has no linear coefficients; fit a "
            "bayesian_ridge model to see the dependency graph",
        )
    rows = [
        {"feature": name, **{k: c.get(k) for k in ("coef", "std", "coef_original", "std_original", "vif")}}
        for name, c in coefs.items()
    ]
    for r in rows:
        vif = r.get("vif")
        r["collinear"] = isinstance(vif, float) and vif > VIF_COLLINEAR
    collinear = [str(r["feature"]) for r in rows if r["collinear"]]
    m = model.metrics
    caption = (
        f"Coefficients of model {model.model_id} ({model.estimator}), fitted on "
        f"{m.get('n_runs', len(model.run_ids))} runs and {m.get('n_rows', '?')} frames: "
        f"standardised "
        "(N per standard deviation of the feature) with ±1 posterior standard deviation; the graph "
        "draws each feature → predicted f_max with width ∝ |coefficient| and colour by sign. "
        f"Intercept {format_number(m.get('intercept_n'))} N. Original-unit coefficients are in the CSV."
        + (
            f" Hatched bars: collinear features (variance inflation factor > {VIF_COLLINEAR:.0f}: "
            f"{', '.join(collinear)}); the model's predictions stand, but how the effect is shared "
            "among them, and so each one's sign, is not determined by the data."
            if collinear else ""
        )
    )
    return Section(
        "dependency",
        caption,
        (
            DataTable.from_records(
                "coefficients",
                ("feature", "coef", "std", "coef_original", "std_original", "vif", "collinear"),
                rows,
            ),
        ),
    )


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
    return Section(
        "volume",
        caption,
        (
            DataTable.from_records(
                "volume_summary", ("rock", "n_runs", "n_frames", "mean_m3", "std_m3", "true_m3"), summary
            ),
            DataTable.from_records(
                "volume_running",
                ("rock", "k", "run_id", "frame_index", "volume_m3", "running_mean_m3", "running_std_m3"),
                running,
            ),
        ),
    )


def vpp_section(
    counts: Rows, per_run: Rows, run_f_max: Rows, features_hash: str | None, delta_n: float
) -> Section:
    """VPP classes of the target obstacle per terrain and rock, and their agreement with the force
    decision of each run.

    ``counts``: ``terrain``, ``rock``, ``S``, ``P``, ``O`` (frames per class), ``n_runs``;
    ``per_run``: ``run_id``, ``vpp_class``, ``n`` (frames); ``run_f_max``: as
    :func:`force_section`'s."""
    if features_hash is None:
        return Section("vpp", "VPP classes.", missing=NO_FEATURES)
    if not counts:
        return Section("vpp", "VPP classes.", missing="no target obstacle in the selected runs")
    f_max = {r["run_id"]: float(r["f_max_n"]) for r in run_f_max if r["valid"]}
    agree: dict[tuple[str, str], int] = {}
    for r in per_run:
        if r["run_id"] in f_max:
            decision = "pushable" if f_max[r["run_id"]] <= delta_n else "not_pushable"
            agree[(r["vpp_class"], decision)] = agree.get((r["vpp_class"], decision), 0) + int(r["n"])
    agree_rows = [
        {"vpp_class": c, "force_decision": d, "n_frames": agree.get((c, d), 0)}
        for c in ("S", "P", "O")
        for d in ("pushable", "not_pushable")
    ]
    total = sum(agree.values())
    good = (
        agree.get(("S", "not_pushable"), 0)
        + agree.get(("P", "pushable"), 0)
        + agree.get(("O", "pushable"), 0)
    )
    n_frames = sum(int(r["S"]) + int(r["P"]) + int(r["O"]) for r in counts)
    share = f"{good / total:.1%}" if total else "n/a (no run with a push event)"
    caption = (
        f"VPP class of the target obstacle in {n_frames} frames of "
        f"{sum(int(r['n_runs']) for r in counts)} runs "
        f"(feature config {features_hash}), per terrain and rock label; agreement with the force "
        f"decision of the run (pushable: f_max ≤ δ = {delta_n:g} N) over {total} frames of "
        f"runs with "
        f"a push: {share} (S agrees with not pushable, P and O with pushable)."
    )
    return Section(
        "vpp",
        caption,
        (
            DataTable.from_records("vpp_counts", ("terrain", "rock", "n_runs", "S", "P", "O"), counts),
            DataTable.from_records("vpp_agreement", ("vpp_class", "force_decision", "n_frames"), agree_rows),
        ),
        facts={"agreement": good / total if total else None},
    )
