"""Benchmark: ingest speed against raw reading, and PointCloud2 decoding against a per-point loop.

Writes a plain MCAP file of 100k-point clouds (x y z rgb, 10 Hz) plus a 500 Hz WrenchStamped stream
(about 500 MB by default), then measures in one run, alternating the contenders:

* raw read of the file (MB/s, from the page cache after a first read);
* the ``mcap`` library iterating every message's bytes without decoding (MB/s);
* ``workbench ingest --no-features`` into a fresh store (decode and store, MB/s) and its ratio to
  the mcap iteration;
* our vectorised PointCloud2 decoder against a per-point ``struct.unpack`` loop (the study's code);
* peak memory of an ingest subprocess, for the full bag and a bag half its size.

Usage: ``python bench/bench_ingest.py [--mb 500] [--repeat 3] [--keep DIR] [--compression zstd|lz4|none]``.
Medians are printed.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

N_POINTS = 100_000
CLOUD_HZ = 10
WRENCH_HZ = 500


def write_bag(path: Path, target_mb: float, seed: int = 0, compression: str = "zstd") -> dict[str, int]:
    """Write the benchmark bag with the mcap writer and rosbags' CDR serialiser."""
    from mcap.writer import CompressionType, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    pc2 = ts.types["sensor_msgs/msg/PointCloud2"]
    pf = ts.types["sensor_msgs/msg/PointField"]
    hdr = ts.types["std_msgs/msg/Header"]
    stamp_t = ts.types["builtin_interfaces/msg/Time"]
    ws = ts.types["geometry_msgs/msg/WrenchStamped"]
    wr = ts.types["geometry_msgs/msg/Wrench"]
    v3 = ts.types["geometry_msgs/msg/Vector3"]
    rng = np.random.default_rng(seed)
    fields = [pf(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")]
    fields.append(pf(name="rgb", offset=12, datatype=7, count=1))
    cloud_bytes = N_POINTS * 16
    n_clouds = max(1, int(target_mb * 1e6 // cloud_bytes))
    n_wrench = n_clouds * WRENCH_HZ // CLOUD_HZ
    t0 = 1_700_000_000 * 10**9

    def msgdef(name: str) -> str:
        return ts.generate_msgdef(name, ros_version=2)[0]

    with path.open("wb") as fh:
        w = Writer(fh, compression=CompressionType[compression.upper()])
        w.start(profile="ros2", library="workbench-bench")
        s_pc = w.register_schema("sensor_msgs/msg/PointCloud2", "ros2msg",
                                 msgdef("sensor_msgs/msg/PointCloud2").encode())
        s_w = w.register_schema("geometry_msgs/msg/WrenchStamped", "ros2msg",
                                msgdef("geometry_msgs/msg/WrenchStamped").encode())
        c_pc = w.register_channel("/camera/points", "cdr", s_pc)
        c_w = w.register_channel("/ft_sensor/wrench", "cdr", s_w)
        base = rng.normal(0, 1, (N_POINTS, 4)).astype(np.float32)
        events = [(t0 + i * 10**9 // CLOUD_HZ, 0, i) for i in range(n_clouds)]
        events += [(t0 + i * 10**9 // WRENCH_HZ, 1, i) for i in range(n_wrench)]
        events.sort()
        for t, kind, i in events:
            stamp = stamp_t(sec=t // 10**9, nanosec=t % 10**9)
            if kind == 0:
                pts = base + np.float32(i * 1e-3)
                pts[:: 997, 0] = np.nan
                msg = pc2(header=hdr(stamp=stamp, frame_id="camera_optical"), height=1,
                          width=N_POINTS, fields=fields, is_bigendian=False, point_step=16,
                          row_step=16 * N_POINTS, data=pts.view(np.uint8).reshape(-1),
                          is_dense=False)
                w.add_message(c_pc, log_time=t, publish_time=t,
                              data=ts.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2"))
            else:
                f = rng.normal(0, 1, 6)
                msg = ws(header=hdr(stamp=stamp, frame_id="ft"),
                         wrench=wr(force=v3(x=f[0], y=f[1], z=f[2]), torque=v3(x=f[3], y=f[4], z=f[5])))
                w.add_message(c_w, log_time=t, publish_time=t,
                              data=ts.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped"))
        w.finish()
    return {"clouds": n_clouds, "wrench": n_wrench}


def raw_read(path: Path) -> float:
    t = time.perf_counter()
    with path.open("rb", buffering=0) as fh:
        while fh.read(16 << 20):
            pass
    return time.perf_counter() - t


def mcap_iterate(path: Path) -> float:
    from mcap.reader import make_reader

    t = time.perf_counter()
    total = 0
    with path.open("rb") as fh:
        for _schema, _channel, message in make_reader(fh).iter_messages():
            total += len(message.data)
    return time.perf_counter() - t


def ingest_once(path: Path, store: Path) -> float:
    from workbench.app.config import IngestConfig
    from workbench.app.ingest import ingest

    shutil.rmtree(store, ignore_errors=True)
    t = time.perf_counter()
    res = ingest([path], store, IngestConfig(), force=True)
    elapsed = time.perf_counter() - t
    if res[0].status != "ingested":
        raise SystemExit(f"ingest failed: {res[0]}")
    return elapsed


def peak_rss_mib(path: Path, store: Path) -> float:
    shutil.rmtree(store, ignore_errors=True)
    code = (
        "import resource,sys\n"
        "from pathlib import Path\n"
        "from workbench.app.config import IngestConfig\n"
        "from workbench.app.ingest import ingest\n"
        f"ingest([Path({str(path)!r})], Path({str(store)!r}), IngestConfig())\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    return int(out.stdout.strip().splitlines()[-1]) / 1024


def decode_ratio(repeat: int) -> tuple[float, float]:
    """Median seconds per 100k-point cloud of (vectorised decode, per-point struct loop).

    Both produce the same thing: float32 xyz of every point (what the study's code unpacks). The
    vectorised decoder runs over a stream of 24 distinct clouds (38 MB, more than the caches hold),
    as in ingest; the loop is timed ``repeat`` times on one of them."""
    from workbench.decode import PointFieldSpec, pointcloud_from_buffer

    rng = np.random.default_rng(1)
    clouds = [memoryview(rng.normal(0, 1, (N_POINTS, 4)).astype(np.float32).view(np.uint8).reshape(-1))
              for _ in range(24)]
    fields = [PointFieldSpec(n, 4 * i, 7) for i, n in enumerate(("x", "y", "z", "rgb"))]
    fast, slow = [], []
    for _ in range(repeat):
        for data in clouds:
            t = time.perf_counter()
            pointcloud_from_buffer(fields, data, width=N_POINTS, height=1, point_step=16,
                                   row_step=16 * N_POINTS, is_bigendian=False, extra_fields=False)
            fast.append(time.perf_counter() - t)
        t = time.perf_counter()
        raw = bytes(clouds[0])
        out = [struct.unpack("fff", raw[i * 16:i * 16 + 12]) for i in range(N_POINTS)]
        np.asarray(out, dtype=np.float32)
        slow.append(time.perf_counter() - t)
    return statistics.median(fast), statistics.median(slow)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mb", type=float, default=500.0, help="bag size in MB")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--keep", type=Path, default=None, help="folder to keep the bag in")
    ap.add_argument("--compression", choices=["zstd", "lz4", "none"], default="zstd",
                    help="MCAP chunk compression of the benchmark bag")
    args = ap.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="wb-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    bag = work / f"bench-{args.compression}.mcap"
    half = work / f"bench-{args.compression}-half.mcap"
    if not bag.exists():
        counts = write_bag(bag, args.mb, compression=args.compression)
        write_bag(half, args.mb / 2, compression=args.compression)
        print(f"wrote {bag} ({bag.stat().st_size / 1e6:.0f} MB): {counts}")
    size_mb = bag.stat().st_size / 1e6
    store = work / "store"
    raw_read(bag)
    raws, its, ings = [], [], []
    for _ in range(args.repeat):
        raws.append(raw_read(bag))
        its.append(mcap_iterate(bag))
        ings.append(ingest_once(bag, store))
    raw_s, it_s, ing_s = (statistics.median(x) for x in (raws, its, ings))
    fast, slow = decode_ratio(args.repeat)
    rss_full = peak_rss_mib(bag, store)
    rss_half = peak_rss_mib(half, store)
    result = {
        "bag_mb": round(size_mb, 1),
        "raw_read_mb_s": round(size_mb / raw_s),
        "mcap_iterate_mb_s": round(size_mb / it_s),
        "ingest_no_features_mb_s": round(size_mb / ing_s),
        "ingest_over_mcap_iterate": round(it_s / ing_s, 3),
        "ingest_over_raw_read": round(raw_s / ing_s, 3),
        "pointcloud2_decode_ms": round(fast * 1e3, 3),
        "struct_loop_ms": round(slow * 1e3, 1),
        "decode_speedup": round(slow / fast, 1),
        "peak_rss_mib_full": round(rss_full),
        "peak_rss_mib_half": round(rss_half),
    }
    print(f"bag: {size_mb:.0f} MB ({args.compression} chunks), medians of {args.repeat}")
    print(f"raw read                 {result['raw_read_mb_s']:>7} MB/s")
    print(f"mcap raw iteration       {result['mcap_iterate_mb_s']:>7} MB/s")
    print(f"ingest --no-features     {result['ingest_no_features_mb_s']:>7} MB/s   "
          f"ratio to mcap iteration {result['ingest_over_mcap_iterate']:.2f} (target >= 0.50), "
          f"to raw read {result['ingest_over_raw_read']:.2f}")
    print(f"PointCloud2 decode       {result['pointcloud2_decode_ms']:>7} ms   struct loop "
          f"{result['struct_loop_ms']} ms   speed-up {result['decode_speedup']}x (target >= 100)")
    print(f"peak RSS of ingest       {result['peak_rss_mib_full']:>7} MiB (full bag), "
          f"{result['peak_rss_mib_half']} MiB (half-size bag)")
    print(json.dumps(result))
    if args.keep is None:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
