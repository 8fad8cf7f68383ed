"""One bad message costs only itself: it is skipped, counted and named in the run's health.

The inputs are MCAP files written by the real ``mcap`` writer with CDR payloads from rosbags'
serialiser, with exactly one payload cut short or one byte flipped afterwards.
"""

from __future__ import annotations

import struct
import subprocess
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from factories import T0_NS, make_clouds, make_wrenches, write_bag
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_typestore

from workbench.app.config import IngestConfig
from workbench.app.ingest import IngestResult, ingest
from workbench.store import Store

HUMBLE = get_typestore(Stores.ROS2_HUMBLE)
WRENCH = "geometry_msgs/msg/WrenchStamped"
FT = "/ft"
FLIPPED_FX = 1224.1686647165213
"""A force whose top byte turned from 0x40 into 0x6f reads 2.9e229 N."""

Payload = tuple[str, str, int, bytes]  # topic, msgtype, log time, CDR bytes


def _header(stamp_ns: int, frame: str) -> Any:
    t = HUMBLE.types
    stamp = t["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    return t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)


def _wrench(stamp_ns: int, force: Sequence[float], torque: Sequence[float]) -> bytes:
    t = HUMBLE.types
    v3 = t["geometry_msgs/msg/Vector3"]
    msg = t[WRENCH](header=_header(stamp_ns, "ft"),
                    wrench=t["geometry_msgs/msg/Wrench"](force=v3(*force), torque=v3(*torque)))
    return bytes(HUMBLE.serialize_cdr(msg, WRENCH))


def _transform(stamp_ns: int, translation: Sequence[float], rotation: Sequence[float]) -> bytes:
    t = HUMBLE.types
    ts = t["geometry_msgs/msg/TransformStamped"](
        header=_header(stamp_ns, "world"), child_frame_id="base_link",
        transform=t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](*translation),
            rotation=t["geometry_msgs/msg/Quaternion"](*rotation)))
    return bytes(HUMBLE.serialize_cdr(t["tf2_msgs/msg/TFMessage"](transforms=[ts]), "tf2_msgs/msg/TFMessage"))


def _pose(stamp_ns: int, position: Sequence[float], orientation: Sequence[float]) -> bytes:
    t = HUMBLE.types
    msg = t["geometry_msgs/msg/PoseStamped"](
        header=_header(stamp_ns, "world"),
        pose=t["geometry_msgs/msg/Pose"](position=t["geometry_msgs/msg/Point"](*position),
                                         orientation=t["geometry_msgs/msg/Quaternion"](*orientation)))
    return bytes(HUMBLE.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped"))


def _cloud(stamp_ns: int, xyz: np.ndarray) -> bytes:
    t = HUMBLE.types
    pf = t["sensor_msgs/msg/PointField"]
    n = xyz.shape[0]
    msg = t["sensor_msgs/msg/PointCloud2"](
        header=_header(stamp_ns, "camera"), height=1, width=n,
        fields=[pf(name=c, offset=4 * i, datatype=7, count=1) for i, c in enumerate("xyz")],
        is_bigendian=False, point_step=12, row_step=12 * n,
        data=np.ascontiguousarray(xyz, np.float32).view(np.uint8).reshape(-1), is_dense=True)
    return bytes(HUMBLE.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2"))


def _write_mcap(path: Path, payloads: Sequence[Payload]) -> Path:
    with path.open("wb") as fh:
        writer = Writer(fh, compression=CompressionType.ZSTD, chunk_size=4096)
        writer.start(profile="ros2", library="workbench-tests")
        channels: dict[str, int] = {}
        for topic, msgtype, log_ns, data in sorted(payloads, key=lambda p: p[2]):
            if topic not in channels:
                text = HUMBLE.generate_msgdef(msgtype, ros_version=2)[0]
                schema = writer.register_schema(msgtype, "ros2msg", text.encode())
                channels[topic] = writer.register_channel(topic, "cdr", schema)
            writer.add_message(channels[topic], log_time=log_ns, publish_time=log_ns, data=data)
        writer.finish()
    return path


def _stamp(i: int) -> int:
    return T0_NS + i * 2_000_000


def _wrench_stream(n: int, spoil: int, how: Callable[[bytes], bytes]) -> list[Payload]:
    rng = np.random.default_rng(7)
    out = []
    for i in range(n):
        force = (FLIPPED_FX, *rng.normal(0, 5, 2)) if i == spoil else tuple(rng.normal(0, 5, 3))
        data = _wrench(_stamp(i), force, tuple(rng.normal(0, 0.5, 3)))
        out.append((FT, WRENCH, _stamp(i), how(data) if i == spoil else data))
    return out


def _truncate(data: bytes) -> bytes:
    return data[:30]


def _flip_fx_top_byte(data: bytes) -> bytes:
    # CDR: 4-byte encapsulation, stamp (8), frame id "ft\0" (4 + 3), aligned to 8 -> forces at 20.
    fx_at = 20
    assert struct.unpack_from("<d", data, fx_at)[0] == FLIPPED_FX
    spoiled = bytearray(data)
    spoiled[fx_at + 7] ^= 0x40 ^ 0x6F
    assert struct.unpack_from("<d", spoiled, fx_at)[0] == pytest.approx(2.9e229, rel=1e-3)
    return bytes(spoiled)


def _ingest_strict(paths: Sequence[Path], store: Path, config: IngestConfig | None = None
                   ) -> list[IngestResult]:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy RuntimeWarning (overflow) would fail the test
        return ingest(list(paths), store, config or IngestConfig())


def _wrench_rows(store: Path, run_id: str | None) -> list[dict[str, Any]]:
    return Store.open(store).query(
        f"SELECT * FROM wrench WHERE run_id = '{run_id}' ORDER BY stamp_ns").to_pylist()


def _run(store: Path, run_id: str | None) -> dict[str, Any]:
    [row] = Store.open(store).query(f"SELECT * FROM runs WHERE run_id = '{run_id}'").to_pylist()
    return row


def test_a_truncated_wrench_among_500_costs_only_itself_and_the_good_bag_is_stored_whole(
        tmp_path: Path) -> None:
    bad = _write_mcap(tmp_path / "bad.mcap", _wrench_stream(500, 250, _truncate))
    good = write_bag(tmp_path / "good.bag", "ros1", make_clouds(3, 200), make_wrenches(100))

    res_bad, res_good = _ingest_strict([bad, good], tmp_path / "store")

    assert res_good.status == "ingested"
    assert (res_good.n_frames, res_good.n_wrench) == (3, 100)
    assert len(_wrench_rows(tmp_path / "store", res_good.run_id)) == 100
    assert res_bad.status == "damaged"
    assert (res_bad.n_wrench, res_bad.n_read) == (499, 500)
    rows = _wrench_rows(tmp_path / "store", res_bad.run_id)
    assert len(rows) == 499
    assert _stamp(250) not in {r["stamp_ns"] for r in rows}
    [warning] = res_bad.warnings
    assert "/ft" in warning
    assert "1 of 500" in warning
    assert "cannot be decoded" in warning
    assert str(_stamp(250)) in warning
    run = _run(tmp_path / "store", res_bad.run_id)
    assert (run["health"], run["n_wrench"], run["warnings"]) == ("damaged", 499, [warning])


def test_the_cli_exits_3_for_a_damaged_input_and_prints_nothing_to_stderr(tmp_path: Path) -> None:
    bad = _write_mcap(tmp_path / "bad.mcap", _wrench_stream(500, 250, _truncate))
    good = write_bag(tmp_path / "good.bag", "ros1", make_clouds(2, 100), make_wrenches(50))

    out = subprocess.run([sys.executable, "-W", "error::RuntimeWarning", "-m", "workbench", "ingest",
                          str(bad), str(good), "--store", str(tmp_path / "store"), "--no-features"],
                         capture_output=True, text=True, check=False)

    assert out.returncode == 3, out.stderr
    assert out.stderr == ""
    assert f"DAMAGED  {bad}" in out.stdout
    assert f"ok       {good}" in out.stdout
    assert str(_stamp(250)) in out.stdout
    assert Store.open(tmp_path / "store").query("SELECT count(*) AS n FROM runs").to_pylist() == [{"n": 2}]


def test_a_flipped_byte_giving_2_9e229_newton_is_dropped_and_counted_without_a_warning(
        tmp_path: Path) -> None:
    bag = _write_mcap(tmp_path / "flip.mcap", _wrench_stream(500, 123, _flip_fx_top_byte))

    [res] = _ingest_strict([bag], tmp_path / "store")

    assert res.status == "damaged"
    assert res.n_wrench == 499
    rows = _wrench_rows(tmp_path / "store", res.run_id)
    assert len(rows) == 499
    assert max(abs(r["fx"]) for r in rows) < 100
    [warning] = res.warnings
    assert "physically implausible" in warning
    assert "1 of 500" in warning
    assert str(_stamp(123)) in warning
    assert "2.9e+229" in warning


@pytest.mark.parametrize("values", [
    (20_000.0, 0.0, 0.0, 0.0, 0.0, 0.0),      # |force| 20 kN
    (8_000.0, 8_000.0, 0.0, 0.0, 0.0, 0.0),   # every component below the limit, the vector above
    (1.0, float("nan"), 0.0, 0.0, 0.0, 0.0),
    (1.0, 2.0, 3.0, float("inf"), 0.0, 0.0),
    (0.0, 0.0, 0.0, 0.0, 0.0, 5_000.0),        # |torque| 5 kN m
])
def test_implausible_samples_are_dropped_in_the_bulk_path_and_one_by_one(
        tmp_path: Path, values: tuple[float, ...]) -> None:
    stream = _wrench_stream(40, -1, _truncate)
    stream[10] = (FT, WRENCH, _stamp(10), _wrench(_stamp(10), values[:3], values[3:]))
    stream[20] = (FT, WRENCH, _stamp(20), _truncate(stream[20][3]))  # forces the one-by-one path too
    stream[30] = (FT, WRENCH, _stamp(30), _wrench(_stamp(30), values[:3], values[3:]))
    bag = _write_mcap(tmp_path / "odd.mcap", stream)

    for batch_rows in (20_000, 1):
        store = tmp_path / f"store{batch_rows}"
        [res] = _ingest_strict([bag], store, IngestConfig(batch_rows=batch_rows))
        assert res.status == "damaged"
        assert res.n_wrench == 37
        stamps = {r["stamp_ns"] for r in _wrench_rows(store, res.run_id)}
        assert len(stamps) == 37
        assert not stamps & {_stamp(10), _stamp(20), _stamp(30)}
        assert any("2 of 40" in w and "implausible" in w for w in res.warnings), res.warnings
        assert any("1 of 40" in w and "cannot be decoded" in w for w in res.warnings), res.warnings


def test_the_limits_are_configurable(tmp_path: Path) -> None:
    stream = _wrench_stream(20, -1, _truncate)
    stream[5] = (FT, WRENCH, _stamp(5), _wrench(_stamp(5), (300.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    bag = _write_mcap(tmp_path / "w.mcap", stream)

    [default] = _ingest_strict([bag], tmp_path / "a")
    [strict] = _ingest_strict([bag], tmp_path / "b", IngestConfig(max_force_n=100.0))

    assert (default.status, default.n_wrench) == ("ingested", 20)
    assert (strict.status, strict.n_wrench) == ("damaged", 19)
    assert "above the 100 N limit" in strict.warnings[0]


def test_a_malformed_point_cloud_is_skipped_and_counted(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    clouds = [("/points", "sensor_msgs/msg/PointCloud2", _stamp(10 * i),
               _cloud(_stamp(10 * i), rng.normal(0, 1, (300, 3)))) for i in range(5)]
    topic, msgtype, log_ns, data = clouds[2]
    clouds[2] = (topic, msgtype, log_ns, data[: len(data) // 2])
    bag = _write_mcap(tmp_path / "c.mcap", clouds + _wrench_stream(30, -1, _truncate))

    [res] = _ingest_strict([bag], tmp_path / "store")

    assert res.status == "damaged"
    assert (res.n_frames, res.n_wrench) == (4, 30)
    [warning] = res.warnings
    assert "/points: 1 of 5" in warning
    assert str(_stamp(20)) in warning


def test_malformed_and_implausible_tf_and_pose_messages_are_skipped_and_counted(tmp_path: Path) -> None:
    unit = (0.0, 0.0, 0.0, 1.0)
    tf = [("/tf", "tf2_msgs/msg/TFMessage", _stamp(i), _transform(_stamp(i), (1.0, 2.0, 0.5), unit))
          for i in range(10)]
    tf[3] = ("/tf", "tf2_msgs/msg/TFMessage", _stamp(3), tf[3][3][:20])
    tf[6] = ("/tf", "tf2_msgs/msg/TFMessage", _stamp(6), _transform(_stamp(6), (float("nan"), 0, 0), unit))
    poses = [("/ee_pose", "geometry_msgs/msg/PoseStamped", _stamp(i) + 1,
              _pose(_stamp(i) + 1, (0.5, 0.1, 0.2), unit)) for i in range(10)]
    poses[4] = ("/ee_pose", "geometry_msgs/msg/PoseStamped", _stamp(4) + 1,
                _pose(_stamp(4) + 1, (3e200, 0.0, 0.0), unit))
    poses[8] = ("/ee_pose", "geometry_msgs/msg/PoseStamped", _stamp(8) + 1,
                _pose(_stamp(8) + 1, (0.5, 0.1, 0.2), (0.0, 0.0, 0.0, 0.0)))
    bag = _write_mcap(tmp_path / "tf.mcap", tf + poses + _wrench_stream(30, -1, _truncate))

    [res] = _ingest_strict([bag], tmp_path / "store")

    assert res.status == "damaged"
    store = Store.open(tmp_path / "store")
    assert store.query("SELECT count(*) AS n FROM tf").to_pylist() == [{"n": 8}]
    assert store.query("SELECT count(*) AS n FROM poses").to_pylist() == [{"n": 8}]
    text = "\n".join(res.warnings)
    assert "/tf: 1 of 10 message(s) skipped, cannot be decoded" in text
    assert "/tf: 1 of 10 message(s) skipped, physically implausible" in text
    assert "/ee_pose: 2 of 10 message(s) skipped, physically implausible" in text
    assert str(_stamp(3)) in text
    assert str(_stamp(6)) in text
    assert str(_stamp(4) + 1) in text


def test_a_failed_input_is_reported_on_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import workbench.app.ingest as ingest_module
    from workbench.core import BagError

    bag = write_bag(tmp_path / "a.bag", "ros1", make_clouds(1, 10), make_wrenches(5))

    def broken(path: Path) -> Any:
        raise BagError(f"{path}: cannot parse definition:\nstring data\nint32 count\n---\nbool ok")

    monkeypatch.setattr(ingest_module, "open_bag", broken)
    res = ingest_module.ingest_one(bag, tmp_path / "store", IngestConfig())

    assert res.status == "failed"
    assert "\n" not in res.message
    assert res.message.startswith(f"{bag}: cannot parse definition:")
    assert "int32" not in res.message
