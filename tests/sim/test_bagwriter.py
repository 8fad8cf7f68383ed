"""Simulated experiments written as real bags: readable by rosbags, mcap and the workbench's own io."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml

from workbench.core import SimError
from workbench.decode import MessageTypes, PointCloud, Wrench, decoder_for
from workbench.io import open_bag
from workbench.sim import (
    BAG_FORMATS,
    TOPIC_CLOUD,
    TOPIC_EE_POSE,
    TOPIC_TF,
    TOPIC_TF_STATIC,
    TOPIC_WRENCH,
    TRUTH_KEY,
    ExperimentResult,
    SimConfig,
    simulate_experiment,
    truth_path,
    write_experiment,
)


def expected_counts(result: ExperimentResult) -> dict[str, int]:
    return {
        TOPIC_CLOUD: len(result.clouds),
        TOPIC_WRENCH: int(result.wrench.log_time_ns.size),
        TOPIC_TF: len({t.stamp_ns for t in result.tf}),
        TOPIC_TF_STATIC: 1,
        TOPIC_EE_POSE: len(result.ee_poses),
    }


@pytest.fixture(scope="module")
def written(experiment: ExperimentResult, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("bags")
    return {fmt: write_experiment(experiment, out / fmt, fmt) for fmt in BAG_FORMATS}


@pytest.mark.parametrize("fmt", ["ros1", "ros2-sqlite3", "ros2-mcap"])
def test_rosbags_reads_back_the_topics_and_counts(fmt: str, written: dict[str, Path],
                                                  experiment: ExperimentResult) -> None:
    from rosbags.highlevel import AnyReader

    with AnyReader([written[fmt]]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        cloud_conn = [c for c in reader.connections if c.topic == TOPIC_CLOUD]
        _, _, raw = next(reader.messages(connections=cloud_conn))
        cloud = reader.deserialize(raw, cloud_conn[0].msgtype)
    assert counts == expected_counts(experiment)
    assert types[TOPIC_CLOUD] == "sensor_msgs/msg/PointCloud2"
    assert types[TOPIC_WRENCH] == "geometry_msgs/msg/WrenchStamped"
    assert types[TOPIC_TF] == types[TOPIC_TF_STATIC] == "tf2_msgs/msg/TFMessage"
    assert types[TOPIC_EE_POSE] == "geometry_msgs/msg/PoseStamped"
    assert (cloud.height, cloud.width) == experiment.clouds[0].xyz_m.shape[:2]
    assert [f.name for f in cloud.fields] == ["x", "y", "z", "rgb"]
    assert cloud.header.frame_id == "camera_optical_frame"


def test_the_mcap_reader_reads_back_plain_mcap_with_the_truth_record(written: dict[str, Path],
                                                                     experiment: ExperimentResult) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with written["mcap"].open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        stats = summary.statistics.channel_message_counts
        counts = {summary.channels[cid].topic: n for cid, n in stats.items()}
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        wrench = next(m for _, _, _, m in reader.iter_decoded_messages(topics=[TOPIC_WRENCH]))
        fh.seek(0)
        metadata = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    assert counts == expected_counts(experiment)
    assert wrench.wrench.force.x == pytest.approx(experiment.wrench.force_n[0, 0])
    assert json.loads(metadata[TRUTH_KEY]["json"]) == experiment.truth
    assert metadata[TRUTH_KEY]["rock"] == json.dumps(experiment.truth["rock"])


@pytest.mark.parametrize("fmt", ["ros2-sqlite3", "ros2-mcap"])
def test_rosbag2_metadata_carries_the_truth(fmt: str, written: dict[str, Path],
                                            experiment: ExperimentResult) -> None:
    meta = yaml.safe_load((written[fmt] / "metadata.yaml").read_text(encoding="utf-8"))
    custom = meta["rosbag2_bagfile_information"]["custom_data"]
    assert json.loads(custom[TRUTH_KEY]) == experiment.truth


@pytest.mark.parametrize("fmt", BAG_FORMATS)
def test_the_sidecar_sits_beside_the_bag(fmt: str, written: dict[str, Path],
                                         experiment: ExperimentResult) -> None:
    bag = written[fmt]
    sidecar = truth_path(bag.parent, experiment.name)
    assert sidecar.name == f"{bag.name.split('.')[0]}.truth.json"
    truth = json.loads(sidecar.read_text(encoding="utf-8"))
    assert truth == experiment.truth
    assert truth["terrain"] in ("uphill", "flat", "downhill")


@pytest.mark.parametrize("fmt", BAG_FORMATS)
def test_the_workbench_reads_and_decodes_every_message_without_warnings(
        fmt: str, written: dict[str, Path], experiment: ExperimentResult) -> None:
    with open_bag(written[fmt]) as reader:
        types = MessageTypes(reader.connections)
        counts: Counter[str] = Counter()
        clouds: list[PointCloud] = []
        wrenches: list[Wrench] = []
        for raw in reader.messages():
            decoder = decoder_for(raw.connection.msgtype)
            assert decoder is not None, raw.connection.msgtype
            record = decoder(raw, types)
            counts[raw.connection.topic] += 1
            if isinstance(record, PointCloud):
                clouds.append(record)
            elif isinstance(record, Wrench):
                wrenches.append(record)
        assert reader.health.warnings == []
        assert not reader.health.damaged
    assert dict(counts) == expected_counts(experiment)
    first = experiment.clouds[0]
    finite = np.isfinite(first.xyz_m[..., 2])
    assert clouds[0].n_valid == int(finite.sum())
    assert np.array_equal(clouds[0].xyz, first.xyz_m[finite])
    assert np.array_equal(clouds[0].fields["rgb"], first.rgb[finite])
    assert wrenches[0].header_stamp_ns == int(experiment.wrench.stamp_ns[0])
    assert wrenches[-1].force_n == pytest.approx(tuple(experiment.wrench.force_n[-1]))


def _files(path: Path) -> dict[str, bytes]:
    items = sorted(path.rglob("*")) if path.is_dir() else [path]
    return {p.name: p.read_bytes() for p in items if p.is_file()}


def test_the_same_seed_gives_byte_identical_bags_in_every_format(tmp_path: Path) -> None:
    cfg = SimConfig()
    first = simulate_experiment(cfg, 21, 5)
    second = simulate_experiment(cfg, 21, 5)
    for fmt in BAG_FORMATS:
        a = write_experiment(first, tmp_path / "a" / fmt, fmt)
        b = write_experiment(second, tmp_path / "b" / fmt, fmt)
        assert _files(a) == _files(b), fmt
        assert truth_path(a.parent, first.name).read_bytes() == truth_path(b.parent, second.name).read_bytes()
    other = simulate_experiment(cfg, 22, 5)
    assert other.truth["rock_position_m"] != first.truth["rock_position_m"]


def test_an_existing_bag_is_not_overwritten(tmp_path: Path, experiment: ExperimentResult) -> None:
    bag = write_experiment(experiment, tmp_path, "ros1")
    before = bag.read_bytes()
    # The same run again (a retried cluster task whose first attempt finished): the bag is kept.
    assert write_experiment(experiment, tmp_path, "ros1") == bag
    assert bag.read_bytes() == before
    sidecar = truth_path(tmp_path, experiment.name)
    assert sorted(p.name for p in tmp_path.iterdir()) == [bag.name, sidecar.name]  # no temporary left
    truth_path(tmp_path, experiment.name).write_text("{}\n")  # the bag of the name is another run's
    with pytest.raises(SimError, match="exists already"):
        write_experiment(experiment, tmp_path, "ros1")
    assert bag.read_bytes() == before
