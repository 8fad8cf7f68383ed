"""Benchmark: perception frames per second of ``workbench ingest`` against the study's pipeline.

Writes one bag of ~100k-point frames of synthetic rock scenes (the perception tests' scene factory:
sloped ground, the study's rocks, one stereo-like camera with depth noise) and measures, in one run:

* (a) ``workbench ingest`` with features on, default config, ``--jobs 2`` (and ``--jobs 1``):
  frames per second over the whole ingest (read, decode, features, store);
* (b) a baseline written here that follows the study's public code: per-point ``struct.unpack``
  decoding, Open3D voxel filter, normals and DBSCAN, cosine ground test, axis-aligned boxes and a
  ``scipy.optimize.least_squares`` ellipsoid from a start of all ones (paper parameters);
* (c) ``compute_frame_features`` alone in this process (CPU time per frame, less sensitive to other
  load on the machine than the frame rates).

Each rate is the median of ``--repeat`` runs; the spread of the runs and the load average are printed
because the machine may be shared.

Usage: ``python bench/bench_features.py [--frames 64] [--baseline-frames 8] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import struct
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "features"))

T0 = 1_700_000_000 * 10**9


def make_frames(n_scenes: int, n_points: int) -> list[np.ndarray]:
    from scenes import Rock, camera_for_points, make_scene  # the perception tests' factory

    rng = np.random.default_rng(0)
    out = []
    cam = camera_for_points(n_points)
    for i in range(n_scenes):
        size = float(rng.uniform(0.15, 0.5))
        rocks = [Rock("hull", float(rng.uniform(1.5, 2.5)), float(rng.uniform(-0.5, 0.5)),
                      (size, size * 0.8, size * 0.6), yaw_deg=float(rng.uniform(0, 90)), seed=i)]
        scene = make_scene(rocks, slope_deg=float(rng.uniform(-12, 12)), camera=cam, seed=i)
        out.append(scene.xyz.astype(np.float32))
    return out


def write_bag(path: Path, frames: list[np.ndarray], n_frames: int) -> None:
    from mcap.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    t = ts.types
    fields = [t["sensor_msgs/msg/PointField"](name=n, offset=4 * i, datatype=7, count=1)
              for i, n in enumerate("xyz")]

    def header(ns: int, frame: str):  # type: ignore[no-untyped-def]
        return t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=ns // 10**9,
                                                                              nanosec=ns % 10**9),
                                        frame_id=frame)

    with path.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="workbench-bench")
        schemas = {name: w.register_schema(name, "ros2msg",
                                           ts.generate_msgdef(name, ros_version=2)[0].encode())
                   for name in ("sensor_msgs/msg/PointCloud2", "tf2_msgs/msg/TFMessage")}
        c_pc = w.register_channel("/camera/points", "cdr", schemas["sensor_msgs/msg/PointCloud2"])
        c_tf = w.register_channel("/tf_static", "cdr", schemas["tf2_msgs/msg/TFMessage"])
        tf = t["geometry_msgs/msg/TransformStamped"](
            header=header(T0, "base_link"), child_frame_id="scene",
            transform=t["geometry_msgs/msg/Transform"](
                translation=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                rotation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
        tf_msg = t["tf2_msgs/msg/TFMessage"](transforms=[tf])
        w.add_message(c_tf, log_time=T0, publish_time=T0,
                      data=ts.serialize_cdr(tf_msg, "tf2_msgs/msg/TFMessage"))
        for i in range(n_frames):
            xyz = frames[i % len(frames)]
            ns = T0 + (i + 1) * 100_000_000
            msg = t["sensor_msgs/msg/PointCloud2"](
                header=header(ns, "scene"), height=1, width=len(xyz), fields=fields, is_bigendian=False,
                point_step=12, row_step=12 * len(xyz), data=xyz.view(np.uint8).reshape(-1), is_dense=True)
            w.add_message(c_pc, log_time=ns, publish_time=ns,
                          data=ts.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2"))
        w.finish()


def ingest_fps(bag: Path, store: Path, n_frames: int, jobs: int) -> float:
    from workbench.app.config import IngestConfig
    from workbench.app.ingest import ingest
    from workbench.app.perception import PerceptionConfig

    shutil.rmtree(store, ignore_errors=True)
    t = time.perf_counter()
    [res] = ingest([bag], store, IngestConfig(), jobs=jobs, perception=PerceptionConfig())
    elapsed = time.perf_counter() - t
    if res.status != "ingested" or res.n_frames != n_frames:
        raise SystemExit(f"ingest failed: {res}")
    return n_frames / elapsed


def _unpack(raw: bytes, n: int) -> np.ndarray:
    """The study's decoder: one ``struct.unpack('fff')`` per point."""
    return np.array([struct.unpack("fff", raw[i * 12:i * 12 + 12]) for i in range(n)], dtype=np.float64)


def baseline_frame(raw: bytes, n: int) -> int:
    """The study's per-frame pipeline as its public code runs it (its node defaults).

    Filter node: decode, 0.05 m voxels, crop to 2 m ahead; segmentation node: decode the filtered
    cloud again, Open3D normals (radius 0.5 m, 30 neighbours) flipped up, median normal, cosine 0.88,
    Open3D DBSCAN (eps 0.15 m, 15 points); feature node: per obstacle an axis-aligned box, the ground
    points under the box enlarged 1.3 times with normals re-estimated, and an ellipsoid by
    ``least_squares`` from all ones."""
    import open3d as o3d
    from scipy.optimize import least_squares

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    pts = _unpack(raw, n)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)).voxel_down_sample(0.05)
    kept = np.asarray(pcd.points)
    kept = kept[kept[:, 0] <= 2.0]
    kept = _unpack(kept.astype(np.float32).tobytes(), len(kept))  # the next node decodes it again
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(kept))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.5, max_nn=30))
    normals = np.asarray(pcd.normals).copy()
    normals[normals[:, 2] < 0] *= -1
    ground_n = np.median(normals, axis=0)
    ground_n /= np.linalg.norm(ground_n)
    ground = np.abs(normals @ ground_n) >= 0.88
    rest = pcd.select_by_index(np.flatnonzero(~ground).tolist())
    labels = np.asarray(rest.cluster_dbscan(eps=0.15, min_points=15)) if len(rest.points) else np.zeros(0)
    xyz = np.asarray(rest.points)
    gpts = kept[ground]
    found = 0
    for k in range(int(labels.max()) + 1 if labels.size else 0):
        obj = xyz[labels == k]
        lo, hi = obj.min(axis=0), obj.max(axis=0)
        centre, half = (lo + hi) / 2, (hi - lo) / 2 * 1.3
        inside = np.all(np.abs(gpts[:, :2] - centre[:2]) <= half[:2], axis=1)
        if inside.sum() >= 3:
            surf = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(gpts[inside]))
            surf.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.5, max_nn=30))
        x, y, z = obj.T
        design = np.column_stack([x * x, y * y, z * z, 2 * x * y, 2 * x * z, 2 * y * z, 2 * x, 2 * y, 2 * z,
                                  np.ones_like(x)])
        least_squares(lambda c, d=design: d @ c - 1.0, np.ones(10))
        found += 1
    return found


def features_ms(frames: list[np.ndarray], repeat: int) -> float:
    """Median CPU milliseconds of ``compute_frame_features`` alone on the frames, in this thread."""
    from threadpoolctl import threadpool_limits

    from workbench.features import compute_frame_features

    times = []
    with threadpool_limits(1):  # as in ingest's frame workers
        for _ in range(repeat):
            for xyz in frames:
                t = time.thread_time()  # this thread's CPU time: other threads' spinning not counted
                compute_frame_features(xyz)
                times.append(time.thread_time() - t)
    return 1e3 * statistics.median(times)


def _spread(values: list[float]) -> str:
    return f"(runs {min(values):.1f} to {max(values):.1f})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=64)
    ap.add_argument("--baseline-frames", type=int, default=8)
    ap.add_argument("--points", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="wb-feat-"))
    frames = make_frames(8, args.points)
    bag = work / "frames.mcap"
    write_bag(bag, frames, args.frames)
    mean_pts = int(np.mean([len(f) for f in frames]))
    print(f"bag: {args.frames} frames of ~{mean_pts} points ({bag.stat().st_size / 1e6:.0f} MB)")
    from workbench.features import load_compiled_kernels

    t = time.perf_counter()
    load_compiled_kernels()  # once per process, as a fresh `workbench ingest` pays it; forks inherit it
    print(f"compiled kernels loaded in {time.perf_counter() - t:.2f} s (not timed below; an empty numba "
          "cache compiles them first)")
    fps2, fps1, base = [], [], []
    for _ in range(args.repeat):
        fps2.append(ingest_fps(bag, work / "s2", args.frames, jobs=2))
        fps1.append(ingest_fps(bag, work / "s1", args.frames, jobs=1))
        t = time.perf_counter()
        for i in range(args.baseline_frames):
            xyz = frames[i % len(frames)]
            baseline_frame(xyz.tobytes(), len(xyz))
        base.append(args.baseline_frames / (time.perf_counter() - t))
    a2, a1, b = (statistics.median(x) for x in (fps2, fps1, base))
    print(f"(a) workbench ingest, features on, --jobs 2: {a2:6.1f} frames/s (target >= 20) {_spread(fps2)}")
    print(f"    workbench ingest, features on, --jobs 1: {a1:6.1f} frames/s {_spread(fps1)}")
    print(f"(b) study-code baseline (struct + Open3D + least_squares): {b:6.2f} frames/s {_spread(base)}")
    print(f"ratio (a)/(b): {a2 / b:.1f}x (target >= 5); jobs 1: {a1 / b:.1f}x   medians of {args.repeat}")
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"(c) compute_frame_features alone: {features_ms(frames, args.repeat):.1f} ms CPU per frame "
          f"(median); load average {load}")
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
