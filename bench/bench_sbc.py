"""Simulation-based calibration: do the 95 % intervals of the linear models cover the truth 95 % of
the time when a run's frames are not independent?

Each replication draws a campaign with known coefficients (``workbench.analysis.calibration``):
``--runs`` training runs and ``--test-runs`` held-out runs of ``--frames`` frames each; the frames of
a run share its run effect (``--run-effect`` N, what the features miss about the rock) and carry a
little frame noise (``--frame-noise`` N on the target, ``--jitter`` of each feature's spread on the
features); a rock needing more than ``--limit`` N holds, and its frames are then observed as "held
at >= limit" (censored). Every estimator is fitted on the same campaigns:

* ``frames``: the default censored model with every frame an independent sample (how it reported
  its uncertainty before issue 16: ``censored_bayes`` fitted without the runs);
* ``runs``: the default as ``workbench fit`` fits it, the same fit with its uncertainty measured
  over runs;
* ``bayesian_ridge`` (with ``--ridge``): the study's model, every frame a sample and every peak an
  exact target.

The table gives, per coefficient, the share of replications whose 95 % interval holds the true
coefficient, the mean reported standard deviation and the actual spread of the estimate's error
(per standard deviation of the feature); then the share of held-out frames whose 95 % predictive
interval holds the force their rock needs (held rocks included: the latent force), and the same for
the moved held-out runs against their observed peak. The target is 90-98 % for the default. The
Monte Carlo standard error of a coverage near 95 % over R replications is about sqrt(0.95 * 0.05 / R)
(1.5 points at R = 200; per coefficient).

Usage: ``python bench/bench_sbc.py [--reps 200] [--runs 40] [--frames 20] [--features 4] [--ridge]``.
"""

from __future__ import annotations

import argparse
import math
import time

OLD, NEW, RIDGE = "frames", "runs", "bayesian_ridge"
LABELS = {OLD: "frames (before)", NEW: "runs (default)", RIDGE: "bayesian_ridge"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--reps", type=int, default=200, help="replications (default 200)")
    parser.add_argument("--runs", type=int, default=40, help="training runs per replication")
    parser.add_argument("--test-runs", type=int, default=20, help="held-out runs per replication")
    parser.add_argument("--frames", type=int, default=20, help="frames per run")
    parser.add_argument("--features", type=int, default=4, help="features")
    parser.add_argument("--run-effect", type=float, default=2.0, help="run effect sd (N)")
    parser.add_argument("--frame-noise", type=float, default=0.2, help="frame noise sd on the target (N)")
    parser.add_argument("--jitter", type=float, default=0.05,
                        help="frame noise on the features (share of their sd)")
    parser.add_argument("--limit", type=float, default=20.0, help="force limit (N): above it the rock holds")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--ridge", action="store_true", help="add the study's bayesian_ridge")
    args = parser.parse_args()

    from workbench.analysis import CalibrationSetup, coverage_study

    setup = CalibrationSetup(n_runs=args.runs, n_test_runs=args.test_runs, frames_per_run=args.frames,
                             n_features=args.features, run_effect_n=args.run_effect,
                             frame_noise_n=args.frame_noise, feature_jitter=args.jitter, limit_n=args.limit)
    names = (OLD, NEW, RIDGE) if args.ridge else (OLD, NEW)
    start, cpu = time.perf_counter(), time.process_time()
    res = coverage_study(setup, names, args.reps, seed=args.seed)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu

    new = res[NEW]
    print(f"simulation-based calibration: {args.reps} replications of {setup.n_runs} training and "
          f"{setup.n_test_runs} held-out runs, {setup.frames_per_run} frames each, {setup.n_features} "
          "features; "
          f"run effect {setup.run_effect_n:g} N, frame noise {setup.frame_noise_n:g} N, feature jitter "
          f"{setup.feature_jitter:g} sd; rocks above {setup.limit_n:g} N held ({new.held_share:.1%} of runs)")
    print()
    head = "".join(f"{LABELS[n]:>24}" for n in names)
    print(f"{'95 % interval coverage':<34}{head}")
    for j, feat in enumerate(setup.feature_names):
        row = "".join(f"{res[n].coef_coverage[j]:>24.3f}" for n in names)
        print(f"{'  coefficient ' + feat:<34}{row}")
    print(f"{'  every coefficient (pooled)':<34}"
          + "".join(f"{res[n].coef_coverage_all:>24.3f}" for n in names))
    print(f"{'  prediction: force needed':<34}" + "".join(f"{res[n].pi_force:>24.3f}" for n in names))
    print(f"{'  prediction: moved runs, peak':<34}" + "".join(f"{res[n].pi_moved:>24.3f}" for n in names))
    print()
    print(f"{'sd per sd of the feature (N)':<34}" + "".join(f"{'reported / actual':>24}" for _ in names))
    for j, feat in enumerate(setup.feature_names):
        row = "".join(f"{res[n].reported_std[j]:>14.3f} / {res[n].actual_std[j]:<7.3f}" for n in names)
        print(f"{'  coefficient ' + feat:<34}{row}")
    print()
    se = math.sqrt(0.95 * 0.05 / args.reps)
    lo, hi = 0.90, 0.98
    checks = [("every coefficient", new.coef_coverage_all), ("prediction: force needed", new.pi_force),
              ("prediction: moved runs", new.pi_moved),
              *((f"coefficient {f}", float(c)) for f, c in zip(setup.feature_names, new.coef_coverage,
                                                                 strict=True))]
    failed = [f"{what} {value:.3f}" for what, value in checks if not lo <= value <= hi]
    verdict = "every coverage within 90-98 %" if not failed else "OUTSIDE 90-98 %: " + ", ".join(failed)
    print(f"censored_bayes, uncertainty over runs: {verdict}")
    print(f"Monte Carlo standard error of one coverage near 95 %: {se:.3f} per coefficient, "
          f"{se / math.sqrt(setup.n_features):.3f} pooled")
    print("fit and predict time: " + ", ".join(f"{LABELS[n]} {res[n].seconds:.1f} s" for n in names)
          + f"; total {wall:.1f} s wall, {cpu:.1f} s CPU; warnings while fitting: "
          + ", ".join(f"{LABELS[n]} {res[n].n_warnings}" for n in names))


if __name__ == "__main__":
    main()
