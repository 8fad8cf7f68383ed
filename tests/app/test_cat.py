"""The cat use case: decoded messages as plain data, for every bag format, with the limit and warnings."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from factories import CLOUD_TOPIC, FORMATS, WRENCH_TOPIC, bag_name, make_clouds, make_wrenches, write_bag
from rosbags.typesys import Stores, get_typestore

from workbench.app.cat import CatRecord, cat_bag, plain_message
from workbench.core import UsageError


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_format_gives_the_same_records_in_log_time_order(tmp_path: Path, fmt: str) -> None:
    clouds, wrenches = make_clouds(2, 20), make_wrenches(6)
    bag = write_bag(tmp_path / bag_name(fmt), fmt, clouds, wrenches)
    got: list[CatRecord] = []
    result = cat_bag(bag, on_message=got.append)
    assert (result.n_messages, result.outcome, result.undecodable_topics) == (8, "ok", ())
    assert [r.log_time_ns for r in got] == sorted(r.log_time_ns for r in got)
    assert sorted({r.topic for r in got}) == [CLOUD_TOPIC, WRENCH_TOPIC]
    last = [r for r in got if r.topic == WRENCH_TOPIC][-1]
    assert last.message["wrench"]["torque"]["z"] == pytest.approx(wrenches[-1].torque[2])
    json.dumps([r.as_dict() for r in got], allow_nan=False)


def test_the_limit_stops_the_reading_and_zero_prints_nothing(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "run.bag", "ros1", make_clouds(1, 10), make_wrenches(50))
    got: list[CatRecord] = []
    assert cat_bag(bag, [WRENCH_TOPIC], limit=7, on_message=got.append).n_messages == 7
    assert len(got) == 7
    assert cat_bag(bag, limit=0, on_message=got.append).outcome == "ok"
    assert len(got) == 7
    with pytest.raises(UsageError, match="--limit must be 0 or more"):
        cat_bag(bag, limit=-1, on_message=got.append)


def test_plain_message_summarises_bytes_and_long_arrays_unless_full() -> None:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    t = ts.types
    data = np.arange(40, dtype=np.uint8)
    covariance = np.full(36, np.nan)
    image = t["sensor_msgs/msg/Image"](header=t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=3, nanosec=4), frame_id="cam"), height=2, width=20,
        encoding="mono8", is_bigendian=0, step=20, data=data)
    plain = plain_message(image)
    assert plain["data"] == {"bytes": 40, "head": bytes(range(16)).hex()}
    assert plain["header"] == {"stamp": {"sec": 3, "nanosec": 4}, "frame_id": "cam"}
    assert plain_message(image, full=True)["data"] == list(range(40))
    pose = t["geometry_msgs/msg/PoseWithCovariance"](pose=t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=1.0, y=-np.inf, z=0.0),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)), covariance=covariance)
    doc = plain_message(pose)
    assert doc["covariance"] == ["NaN"] * 36  # 36 numbers is not long: printed in full
    assert doc["pose"]["position"] == {"x": 1.0, "y": "-Infinity", "z": 0.0}
    assert math.isnan(float(doc["covariance"][0]))  # what float() reads back
    json.dumps(doc, allow_nan=False)
    field = t["sensor_msgs/msg/PointField"](name="x", offset=0, datatype=7, count=1)
    assert plain_message(field) == {"name": "x", "offset": 0, "datatype": 7, "count": 1}
