"""Factories for the analysis and model tests: synthetic runs whose peak push force follows a known
linear law of the obstacle features, written into a real store (runs, wrench, obstacles,
push_events) or returned as arrays."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from workbench.analysis import FEATURE_COLUMNS, DatasetConfig
from workbench.core import config_hash
from workbench.store import Store

T0_NS = 1_700_000_000_000_000_000
FEATURES_HASH = "f0f0f0f0f0f0f0f0"
PUSH_HASH = config_hash(DatasetConfig().push)
CLOUD_TOPIC = "/camera/points"
WRENCH_TOPIC = "/ft_sensor/wrench"

LAW: Mapping[str, float] = {"volume_m3": 900.0, "shape_score": 30.0, "theta_rad": 25.0, "cx": -1.5}
"""Coefficients (N per unit) of the synthetic law f_max = INTERCEPT + sum(LAW[k] * feature_k) + noise."""
INTERCEPT_N = 4.0

# plausible ranges of every obstacle feature: (mean, sd)
_RANGES: Mapping[str, tuple[float, float]] = {
    "cx": (2.0, 0.5), "cy": (0.0, 0.3), "cz": (0.05, 0.02), "dx": (0.2, 0.05), "dy": (0.2, 0.05),
    "dz": (0.15, 0.04), "volume_m3": (0.01, 0.005), "shape_rms": (0.02, 0.005), "shape_score": (0.15, 0.04),
    "n_points": (400.0, 100.0), "n_surface": (900.0, 200.0), "nx": (0.0, 0.05), "ny": (0.0, 0.05),
    "nz": (0.99, 0.005), "theta_rad": (1.57, 0.08), "slope_rad": (0.0, 0.1), "g": (0.5, 0.15),
}


@dataclass(frozen=True)
class LinearCampaign:
    """Run-level features (n_runs, d) in FEATURE_COLUMNS order, per-frame features
    (n_runs, frames, d), the runs' f_max (n_runs,)."""

    run_features: np.ndarray
    frame_features: np.ndarray
    f_max_n: np.ndarray

    def column(self, name: str) -> int:
        return FEATURE_COLUMNS.index(name)


def linear_campaign(n_runs: int, frames_per_run: int, *, seed: int = 0, noise_n: float = 1.0,
                    jitter: float = 0.0) -> LinearCampaign:
    """Runs with random features; f_max follows :data:`LAW` plus N(0, noise_n) per run; each frame
    sees the run's features plus relative noise ``jitter`` (perception noise; 0: identical frames)."""
    rng = np.random.default_rng(seed)
    d = len(FEATURE_COLUMNS)
    mean = np.array([_RANGES[c][0] for c in FEATURE_COLUMNS])
    sd = np.array([_RANGES[c][1] for c in FEATURE_COLUMNS])
    runs = mean + sd * rng.normal(size=(n_runs, d))
    beta = np.array([LAW.get(c, 0.0) for c in FEATURE_COLUMNS])
    f_max = INTERCEPT_N + runs @ beta + rng.normal(scale=noise_n, size=n_runs)
    frames = runs[:, None, :] + jitter * sd * rng.normal(size=(n_runs, frames_per_run, d))
    for name in ("n_points", "n_surface"):  # integer columns
        j = FEATURE_COLUMNS.index(name)
        runs[:, j] = np.round(runs[:, j])
        frames[:, :, j] = np.round(frames[:, :, j])
    return LinearCampaign(runs, frames, f_max)


def force_trace(f_max_n: float, *, seed: int = 0, rate_hz: float = 200.0, t0_ns: int = T0_NS,
                noise_n: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """A push recorded by an F/T sensor: 1 s quiet, a 0.5 s ramp to ``f_max_n``, 0.5 s held, release."""
    t = np.arange(0.0, 3.0, 1.0 / rate_hz)
    mag = np.interp(t, [0.0, 1.0, 1.5, 2.0, 2.05, 3.0], [0.0, 0.0, f_max_n, f_max_n, 0.0, 0.0])
    rng = np.random.default_rng(seed)
    force = mag[:, None] * np.array([1.0, 0.0, 0.0]) + np.array([0.3, -0.2, 2.9])
    force = force + rng.normal(scale=noise_n, size=force.shape)
    return t0_ns + np.round(t * 1e9).astype(np.int64), force


def write_run(store: Store, run_id: str, source_path: str, *, wrench: tuple[np.ndarray, np.ndarray] | None,
              n_frames: int = 0) -> None:
    """Commit a run: its ``runs`` row and (optionally) its wrench samples."""
    with store.begin_run(run_id) as w:
        n_wrench = 0 if wrench is None else int(wrench[0].size)
        if wrench is not None:
            stamps, force = wrench
            w.append("wrench", {"stamp_ns": stamps, "log_time_ns": stamps, "topic": WRENCH_TOPIC,
                                "frame_id": "ft_sensor", "fx": force[:, 0], "fy": force[:, 1],
                                "fz": force[:, 2], "tx": np.zeros(n_wrench), "ty": np.zeros(n_wrench),
                                "tz": np.zeros(n_wrench)})
        w.append("runs", {
            "source_path": [source_path], "format": ["mcap"], "storage": ["mcap"], "compression": ["none"],
            "size_bytes": [1], "start_ns": [T0_NS], "end_ns": [T0_NS + 3 * 10**9], "duration_s": [3.0],
            "n_messages_announced": [None], "n_messages_read": [n_wrench + n_frames], "n_frames": [n_frames],
            "n_wrench": [n_wrench], "health": ["ok"], "warnings": [[]], "ingested_at_ns": [T0_NS],
            "workbench_version": ["test"], "config_json": ["{}"], "features_config_hash": [FEATURES_HASH],
        })
        w.commit()


def write_obstacles(store: Store, run_id: str, frames: np.ndarray, *, vpp_class: str | Sequence[str] = "P",
                    features_hash: str = FEATURES_HASH, with_clutter: bool = True) -> None:
    """Commit the run's obstacles: one target per frame with features ``frames`` (n, d) in
    FEATURE_COLUMNS order, plus (``with_clutter``) one non-target obstacle per frame."""
    n = frames.shape[0]
    classes = [vpp_class] * n if isinstance(vpp_class, str) else list(vpp_class)
    cols: dict[str, object] = {
        "stamp_ns": T0_NS + np.arange(n, dtype=np.int64) * 200_000_000,
        "frame_index": np.arange(n), "topic": CLOUD_TOPIC, "obstacle": np.zeros(n, dtype=np.int64),
        "is_target": np.ones(n, dtype=bool), "vpp_class": classes,
    }
    for j, name in enumerate(FEATURE_COLUMNS):
        cols[name] = frames[:, j]
    with store.begin_run(run_id, scope_key=features_hash) as w:
        w.append("obstacles", cols)
        if with_clutter:
            clutter = dict(cols)
            clutter["obstacle"] = np.ones(n, dtype=np.int64)
            clutter["is_target"] = np.zeros(n, dtype=bool)
            clutter["cx"] = frames[:, FEATURE_COLUMNS.index("cx")] + 5.0
            w.append("obstacles", clutter)
        w.commit()


def write_push_events(store: Store, run_id: str, f_max_n: Sequence[float], *, push_hash: str = PUSH_HASH,
                      peak_ns: Sequence[int] | None = None, outcome: str = "unknown") -> None:
    """Commit push events with the given peaks (an empty list: the detector ran and found none)."""
    n = len(f_max_n)
    peaks = list(peak_ns) if peak_ns is not None else [T0_NS + (i + 1) * 10**9 for i in range(n)]
    with store.begin_run(run_id, scope_key=push_hash) as w:
        if n:
            w.append("push_events", {
                "topic": WRENCH_TOPIC, "event": np.arange(n), "onset_ns": np.asarray(peaks) - 500_000_000,
                "trigger_ns": np.asarray(peaks) - 450_000_000, "peak_ns": peaks,
                "end_ns": np.asarray(peaks) + 500_000_000, "f_max_n": f_max_n,
                "f_max_raw_n": np.asarray(f_max_n) + 0.1, "plateau_n": f_max_n, "plateau_s": 0.5,
                "duration_s": 1.0, "outcome_guess": outcome, "baseline_n": 3.0, "noise_n": 0.05,
                "threshold_n": 0.5, "n_samples": 200, "ended_in_contact": False, "saturated": False})
        w.commit()


def store_campaign(root: object, campaign: LinearCampaign, *, names: Sequence[str] | None = None,
                   wrench: bool = False) -> tuple[Store, list[str]]:
    """A store holding ``campaign``: each run with its obstacles and (``wrench`` False) its push
    event written directly, or (``wrench`` True) a force trace for the push detector to find."""
    from pathlib import Path

    store = Store.open(Path(str(root)), create=True)
    run_ids = []
    for i in range(campaign.f_max_n.size):
        run_id = f"run{i:04d}"
        terrain = ("uphill", "flat", "downhill")[i % 3]
        name = names[i] if names is not None else f"bag_{terrain}_rock{i % 6}_{i}"
        f_max = float(campaign.f_max_n[i])
        write_run(store, run_id, f"/data/{name}.bag",
                  wrench=force_trace(f_max, seed=i) if wrench else None,
                  n_frames=campaign.frame_features.shape[1])
        write_obstacles(store, run_id, campaign.frame_features[i])
        if not wrench:
            write_push_events(store, run_id, [f_max])
        run_ids.append(run_id)
    return store, run_ids
