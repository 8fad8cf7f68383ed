"""``workbench cat``: a bag's messages, decoded, as JSON lines (one object per message, strict JSON), for
every format the readers support; --topic, --limit, --full; unknown topics and undecodable types."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from factories import CLOUD_TOPIC, T0_NS, WRENCH_TOPIC, bag_name, make_clouds, make_wrenches, write_bag


def run(*args: str | Path, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "workbench", *map(str, args)], capture_output=True,
                          text=True, check=False, timeout=timeout)


def _no_constant(name: str) -> Any:
    raise ValueError(f"not strict JSON: {name}")


def json_lines(stdout: str) -> list[dict[str, Any]]:
    """Every line of ``stdout`` as strict JSON (NaN or Infinity literals fail)."""
    return [json.loads(line, parse_constant=_no_constant) for line in stdout.splitlines()]


@pytest.mark.parametrize("fmt", ["ros1", "ros2-sqlite3", "ros2-mcap"])  # plain MCAP: below, and tests/app
def test_cat_prints_the_decoded_messages_of_a_topic_as_json_lines_up_to_the_limit(tmp_path: Path,
                                                                                  fmt: str) -> None:
    clouds, wrenches = make_clouds(2, 50), make_wrenches(8)
    bag = write_bag(tmp_path / bag_name(fmt), fmt, clouds, wrenches)
    res = run("cat", bag, "--topic", WRENCH_TOPIC, "--limit", "5")
    assert res.returncode == 0, res.stderr
    assert res.stderr == ""
    lines = json_lines(res.stdout)
    assert len(lines) == 5
    assert {tuple(line) for line in lines} == {("topic", "log_time_ns", "msgtype", "message")}
    assert [line["log_time_ns"] for line in lines] == [w.stamp_ns for w in wrenches[:5]]
    first = lines[0]
    assert (first["topic"], first["msgtype"]) == (WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped")
    force = first["message"]["wrench"]["force"]
    assert [force["x"], force["y"], force["z"]] == pytest.approx(wrenches[0].force)
    assert first["message"]["header"]["stamp"] == {"sec": T0_NS // 10**9, "nanosec": 0}
    assert first["message"]["header"]["frame_id"] == "ft"


def test_without_a_topic_every_topic_is_printed_in_log_time_order_with_clouds_bytes_summarised(
        tmp_path: Path) -> None:
    clouds, wrenches = make_clouds(2, 500), make_wrenches(3)
    bag = write_bag(tmp_path / "run.bag", "ros1", clouds, wrenches)
    res = run("cat", bag)
    assert res.returncode == 0, res.stderr
    lines = json_lines(res.stdout)
    assert len(lines) == 5
    times = [line["log_time_ns"] for line in lines]
    assert times == sorted(times)
    [cloud, _] = [line["message"] for line in lines if line["topic"] == CLOUD_TOPIC]
    raw = np.ascontiguousarray(clouds[0].xyz, dtype=np.float32).tobytes()
    assert cloud["data"] == {"bytes": 500 * 12, "head": raw[:16].hex()}  # not 6000 numbers
    assert [f["name"] for f in cloud["fields"]] == ["x", "y", "z"]
    assert "FLOAT32" not in cloud["fields"][0]  # the message's constants are not fields
    assert len(res.stdout) < 3000
    full = run("cat", bag, "--topic", CLOUD_TOPIC, "--limit", "1", "--full")
    [line] = json_lines(full.stdout)
    assert bytes(line["message"]["data"]) == raw


def _odd_mcap(path: Path) -> Path:
    """A plain MCAP (ros2msg/cdr) with a LaserScan of 500 ranges (NaN and inf among them), a String, and
    a topic of a type nobody can decode (no definition, not a ROS 2 Humble type)."""
    from mcap.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    t = ts.types
    ranges = np.linspace(0.5, 5.0, 500, dtype=np.float32)
    ranges[[3, 4]] = [np.nan, np.inf]
    stamp = t["builtin_interfaces/msg/Time"](sec=1, nanosec=5)
    header = t["std_msgs/msg/Header"](stamp=stamp, frame_id="laser")
    scan = t["sensor_msgs/msg/LaserScan"](header=header, angle_min=-1.0, angle_max=1.0, angle_increment=0.004,
                                          time_increment=0.0, scan_time=0.1, range_min=0.1, range_max=30.0,
                                          ranges=ranges, intensities=np.zeros(0, dtype=np.float32))
    text = t["std_msgs/msg/String"](data="hello")
    with path.open("wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="workbench-tests")
        chans = {}
        for topic, msgtype in (("/scan", "sensor_msgs/msg/LaserScan"), ("/chatter", "std_msgs/msg/String")):
            msgdef = ts.generate_msgdef(msgtype, ros_version=2)[0]
            sid = w.register_schema(msgtype, "ros2msg", msgdef.encode())
            chans[topic] = w.register_channel(topic, "cdr", sid)
        odd = w.register_channel("/odd", "cdr", w.register_schema("my_pkg/msg/Odd", "ros2msg", b""))
        for i in range(3):
            ns = T0_NS + i * 1000
            w.add_message(odd, log_time=ns, publish_time=ns, data=b"\x00\x01\x00\x00garbage")
            w.add_message(chans["/scan"], log_time=ns + 1, publish_time=ns + 1,
                          data=bytes(ts.serialize_cdr(scan, "sensor_msgs/msg/LaserScan")))
            w.add_message(chans["/chatter"], log_time=ns + 2, publish_time=ns + 2,
                          data=bytes(ts.serialize_cdr(text, "std_msgs/msg/String")))
        w.finish()
    return path


def test_an_undecodable_type_is_one_warning_and_the_other_topics_are_printed_in_strict_json(
        tmp_path: Path) -> None:
    bag = _odd_mcap(tmp_path / "odd.mcap")
    res = run("cat", bag)
    assert res.returncode == 0, res.stderr
    [warning] = res.stderr.splitlines()
    assert warning.startswith("warning: topic /odd (my_pkg/msg/Odd): not decodable")
    lines = json_lines(res.stdout)
    assert [line["topic"] for line in lines] == ["/scan", "/chatter"] * 3
    ranges = lines[0]["message"]["ranges"]
    assert (ranges["length"], ranges["dtype"]) == (500, "float32")
    assert ranges["head"][:5] == [0.5, pytest.approx(0.509018, abs=1e-6), pytest.approx(0.518036, abs=1e-6),
                                  "NaN", "Infinity"]
    assert lines[1]["message"] == {"data": "hello"}
    only = run("cat", bag, "--topic", "/odd")  # nothing the user asked for can be decoded
    assert only.returncode == 1
    assert only.stdout == ""
    assert len(only.stderr.splitlines()) == 1


def test_an_unknown_topic_is_one_line_naming_the_bag_and_listing_its_topics(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "run.mcap", "mcap-ros2", make_clouds(1, 10), make_wrenches(2))
    res = run("cat", bag, "--topic", WRENCH_TOPIC, "--topic", "/nope")
    assert res.returncode == 2
    assert res.stdout == ""
    assert res.stderr.strip() == (f"workbench: error: {bag}: no topic '/nope' in the bag; its topics: "
                                  f"{CLOUD_TOPIC}, {WRENCH_TOPIC}")


def test_a_reader_that_stops_early_ends_cat_quietly(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "run.bag", "ros1", make_clouds(1, 10), make_wrenches(3000))
    proc = subprocess.run(f"{sys.executable} -m workbench cat {bag} | head -n 2", shell=True,
                          capture_output=True, text=True, check=False, timeout=120)
    assert len(json_lines(proc.stdout)) == 2
    assert "Traceback" not in proc.stderr
    assert "Error" not in proc.stderr


@pytest.mark.parametrize(("relative", "topic", "msgtype"), [
    ("ros1-pnpush-netft/ft_test.bag", "/netft_data", "geometry_msgs/msg/WrenchStamped"),
    ("ros2-truck-icp-mcap/outlier.mcap", None, "sensor_msgs/msg/PointCloud2"),  # rosbag2 MCAP folder
    ("synthetic-rosbags-rs/test_bag_sqlite3", None, None),
    ("ros2-evo-nav2-mcap/nav2_turtlebot.mcap", "/odom", "nav_msgs/msg/Odometry"),  # plain MCAP
])
def test_real_bags_of_every_format_print_their_messages(realbags: Path, relative: str, topic: str | None,
                                                         msgtype: str | None) -> None:
    res = run("cat", realbags / relative, *(("--topic", topic) if topic else ()), "--limit", "3")
    assert res.returncode == 0, res.stderr
    lines = json_lines(res.stdout)
    assert len(lines) == 3
    if topic is not None:
        assert {line["topic"] for line in lines} == {topic}
    if msgtype is not None:
        assert {line["msgtype"] for line in lines} == {msgtype}
    assert all(isinstance(line["message"], dict) and line["message"] for line in lines)
    assert max(len(text) for text in res.stdout.splitlines()) < 4000  # a 963 kB cloud is a summary
