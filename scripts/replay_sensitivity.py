"""How sensitive is a simulated push to its initial state? (Evidence for issue 8's self-consistency.)

For each run index of a campaign (in memory, no bags): the twin built from the run's truth sidecar,
driven by the simulator's own push command, against the simulator's clean force; then the same
twin with the rock moved by ``--offset`` metres, against the logged (noisy) force.

Usage: ``python scripts/replay_sensitivity.py [--seed 0] [--offset 1e-7] INDEX...`` (e.g. 3 4 9).
Prints, per run: when the two force traces first differ by 1e-6, 1e-3, 0.1 and 1 N, and the
nrmse_50ms of the replay from the sidecar's pose and from the offset pose.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses

import numpy as np

from workbench.replay import PushLog, ReplayCase, ReplayParams, replay_case
from workbench.replay.command import predetermined_command
from workbench.replay.session import _heading_in_world, build_twin
from workbench.sim import SimConfig, simulate_experiment, truth_height_map
from workbench.twin import PushTwin


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("indices", type=int, nargs="+")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--offset", type=float, default=1e-7)
    args = ap.parse_args()
    params = ReplayParams()
    for i in args.indices:
        res = simulate_experiment(SimConfig(), args.seed, i)
        w, poses = res.wrench, res.ee_poses
        log = PushLog(wrench_ns=np.asarray(w.stamp_ns), force_n=np.asarray(w.force_n),
                      pose_ns=np.array([p.header_stamp_ns for p in poses]),
                      pose_m=np.array([p.position_m for p in poses]),
                      pose_quat_xyzw=np.array([p.orientation_xyzw for p in poses]),
                      moved=bool(res.truth["moved"]))
        case = ReplayCase(res.name, "truth", log, truth=res.truth, terrain=truth_height_map(res.truth))
        spec = build_twin(case, params)
        with PushTwin(spec.ground, spec.rock, params.physics, params.arm) as twin:
            twin.place_rock(spec.position_m, spec.quat_xyzw)
            cmd = predetermined_command(twin, spec.normal, _heading_in_world(spec), params)
            twin.place_arm(cmd.frame)
            trace = twin.push(cmd.targets_m, record_every=2)
        sim = np.asarray(w.force_clean_n)[-len(trace.force_n):, 0]
        diff = np.abs(sim - trace.force_n[:, 0])
        firsts = []
        for thr in (1e-6, 1e-3, 0.1, 1.0):
            k = int(np.argmax(diff > thr)) if (diff > thr).any() else -1
            firsts.append(f">{thr:g} N at {k * 0.002:.3f} s" if k >= 0 else f">{thr:g} N never")
        moved = copy.deepcopy(dict(res.truth))
        moved["rock_position_m"] = [moved["rock_position_m"][0] + args.offset, *moved["rock_position_m"][1:]]
        errs = []
        for truth in (res.truth, moved):
            out = replay_case(dataclasses.replace(case, truth=truth), params)
            errs.append(out.comparison.nrmse_50ms if out.comparison else float("nan"))
        print(f"{res.name}: moved {res.truth['moved']}; exact command vs simulator: {', '.join(firsts)}; "
              f"nrmse_50ms from the sidecar pose {errs[0]:.3f}, offset by {args.offset:g} m {errs[1]:.3f}")


if __name__ == "__main__":
    main()
