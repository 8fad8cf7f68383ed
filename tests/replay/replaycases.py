"""Replay test data: simulated experiments in memory turned into replay cases (no bag needed)."""

from __future__ import annotations

import functools

import numpy as np

from workbench.replay import PushLog, ReplayCase
from workbench.sim import ExperimentResult, SimConfig, simulate_experiment, truth_height_map
from workbench.twin import PhysicsConfig


@functools.lru_cache(maxsize=32)
def experiment(index: int, mu: float = 0.6, seed: int = 0) -> ExperimentResult:
    """Run ``index`` of a campaign with static friction ``mu`` (kinetic 3/4 of it, the twin's ratio)."""
    cfg = SimConfig(physics=PhysicsConfig(mu_static=mu, mu_kinetic=mu * 0.75))
    return simulate_experiment(cfg, seed, index)


def truth_case(result: ExperimentResult, with_poses: bool = True) -> ReplayCase:
    """The replay case of an in-memory experiment, its twin from the ground truth (on the terrain the
    truth records, as the app gives it)."""
    w = result.wrench
    poses = result.ee_poses
    log = PushLog(
        wrench_ns=np.asarray(w.stamp_ns, dtype=np.int64),
        force_n=np.asarray(w.force_n, dtype=np.float64),
        pose_ns=np.array([p.header_stamp_ns for p in poses], dtype=np.int64) if with_poses else None,
        pose_m=np.array([p.position_m for p in poses], dtype=np.float64) if with_poses else None,
        pose_quat_xyzw=(np.array([p.orientation_xyzw for p in poses], dtype=np.float64) if with_poses
                        else None),
        moved=bool(result.truth["moved"]),
    )
    return ReplayCase(result.name, "truth", log, truth=result.truth, terrain=truth_height_map(result.truth))
