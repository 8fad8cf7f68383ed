"""A large bag read by chunk-range tasks and merged gives the run a whole-bag ingest gives.

The bags are simulated pushes (clouds, a 500 Hz wrench stream, tf, poses, one push) written by the
real writers (about 12 MB, 11 chunks); the split threshold is made small instead of the bag big.
Every run table and the push events are compared in full, row order included, except the one
wall-clock column, ``runs.ingested_at_ns`` (and the manifests' ``committed_ns``, not a table).
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pyarrow as pa
import pytest
import yaml
from heard import Heard

from workbench.app.config import IngestConfig
from workbench.app.ingest import IngestResult, ingest
from workbench.core.progress import listening
from workbench.features import PushConfig
from workbench.io import open_bag
from workbench.sim import SimConfig, simulate_experiment
from workbench.sim.bagwriter import write_experiment
from workbench.store import Store, tables_in_scope

SPLIT = 3 << 20
"""Split threshold of the tests: the 12 MB bags are cut into about four ranges."""
WALL_CLOCK = {"runs": ["ingested_at_ns"]}


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("bags")
    result = simulate_experiment(SimConfig(), 3, 4)  # rock4 pushed uphill: it moves
    written = {fmt: write_experiment(result, out / fmt, fmt) for fmt in ("ros1", "ros2-mcap", "mcap")}
    written["ros2-split"] = _split_files(write_experiment(result, out / "whole-db3", "ros2-sqlite3"),
                                         out / "split")
    return written


def _split_files(bag: Path, out: Path) -> Path:
    """The sqlite3 bag as two storage files under one metadata.yaml, cut at its middle log time."""
    import sqlite3

    [db] = bag.glob("*.db3")
    out.mkdir()
    con = sqlite3.connect(db)
    lo, hi = con.execute("SELECT MIN(timestamp), MAX(timestamp) FROM messages").fetchone()
    con.close()
    middle = (lo + hi) // 2
    names = []
    for i, where in enumerate((f"timestamp < {middle}", f"timestamp >= {middle}")):
        name = f"split_{i}.db3"
        shutil.copyfile(db, out / name)
        con = sqlite3.connect(out / name)
        con.execute(f"DELETE FROM messages WHERE NOT ({where})")
        con.commit()
        con.execute("VACUUM")
        con.close()
        names.append(name)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    info["relative_file_paths"] = names
    info["files"] = []
    (out / "metadata.yaml").write_text(yaml.safe_dump(meta))
    return out


def _ingest(bag: Path, root: Path, split_bytes: int, jobs: int = 2) -> tuple[IngestResult, list[str]]:
    heard = Heard()
    with listening(heard):
        [result] = ingest([bag], root, IngestConfig(split_bytes=split_bytes), jobs=jobs, perception=None,
                          push=PushConfig())
    return result, heard.items


def _tables(root: Path) -> Iterator[tuple[str, pa.Table]]:
    store = Store.open(root)
    for schema in tables_in_scope("run"):
        yield schema.name, store.table(schema.name).drop_columns(WALL_CLOCK.get(schema.name, []))
    yield "push_events", store.table("push_events")
    [run_id] = store.run_ids()
    manifest = store.manifest(run_id)
    yield "provenance", pa.table({"json": [str(sorted(manifest["provenance"].items()))]})  # type: ignore[union-attr]
    assert not any((root / "staging").iterdir())  # no part left behind


def _assert_same(whole: Path, split: Path) -> None:
    for (name, a), (_, b) in zip(_tables(whole), _tables(split), strict=True):
        assert a.equals(b), name


@pytest.mark.parametrize("fmt", ["ros1", "ros2-mcap", "mcap", "ros2-split"])
def test_a_bag_read_by_chunk_ranges_gives_the_whole_bag_tables(bags: dict[str, Path], tmp_path: Path,
                                                               fmt: str) -> None:
    whole, _ = _ingest(bags[fmt], tmp_path / "whole", 0)
    split, items = _ingest(bags[fmt], tmp_path / "split", SPLIT)
    parts = [i for i in items if " part " in i]
    assert len(parts) >= 2, items  # it was split, one task per range
    assert (whole.status, whole.n_frames, whole.n_wrench, whole.n_read, whole.n_pushes) == (
        split.status, split.n_frames, split.n_wrench, split.n_read, split.n_pushes)
    assert whole.n_pushes
    assert whole.n_frames > 10
    assert whole.warnings == split.warnings
    _assert_same(tmp_path / "whole", tmp_path / "split")


def test_with_one_worker_a_large_bag_is_read_whole(bags: dict[str, Path], tmp_path: Path) -> None:
    _, items = _ingest(bags["ros1"], tmp_path / "one", SPLIT, jobs=1)
    assert not any(" part " in i for i in items)


def test_a_bag_with_a_damaged_chunk_has_the_same_health_split_or_not(bags: dict[str, Path],
                                                                     tmp_path: Path) -> None:
    bag = tmp_path / "damaged.bag"
    shutil.copyfile(bags["ros1"], bag)
    with open_bag(bag) as reader:
        chunks = sorted(reader._chunks, key=lambda c: c.pos)  # the index stays intact: only chunk data
    data = bytearray(bag.read_bytes())
    for chunk in (chunks[2], chunks[7]):
        middle = chunk.data_pos + chunk.data_len // 2
        data[middle:middle + 64] = b"\xff" * 64  # record lengths past the chunk's end
    bag.write_bytes(bytes(data))
    whole, _ = _ingest(bag, tmp_path / "whole", 0)
    split, items = _ingest(bag, tmp_path / "split", SPLIT)
    assert sum(" part " in i for i in items) >= 2
    assert whole.status == split.status == "damaged"
    assert len([w for w in whole.warnings if "cut short or damaged" in w]) == 2
    assert whole.warnings == split.warnings
    _assert_same(tmp_path / "whole", tmp_path / "split")


def test_a_truncated_real_bag_is_not_split_and_reads_as_before(realbags: Path, tmp_path: Path) -> None:
    bag = realbags / "ros1-webviz-fixtures/invalid.bag"
    whole, _ = _ingest(bag, tmp_path / "whole", 0)
    split, items = _ingest(bag, tmp_path / "split", 1)
    assert not any(" part " in i for i in items)  # its index is past the end: one task, one scan
    assert whole.status == split.status == "damaged"
    assert whole.warnings == split.warnings
    _assert_same(tmp_path / "whole", tmp_path / "split")


def test_parts_a_killed_ingest_left_in_staging_are_swept_and_the_rerun_is_clean(
        bags: dict[str, Path], tmp_path: Path) -> None:
    _ingest(bags["mcap"], tmp_path / "whole", 0)
    root = tmp_path / "split"
    Store.open(root, create=True)
    [run_id] = Store.open(tmp_path / "whole").run_ids()
    stale = root / "staging" / run_id / "parts" / "000001"
    stale.mkdir(parents=True)
    (stale / "frames.parquet").write_bytes(b"half a part, as a SIGKILL leaves it")
    result, items = _ingest(bags["mcap"], root, SPLIT)
    assert result.status == "ingested"
    assert sum(" part " in i for i in items) >= 2
    _assert_same(tmp_path / "whole", root)


def test_a_merge_that_fails_leaves_no_run_and_no_parts(bags: dict[str, Path], tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    from workbench.app import ingest as ingest_module

    def broken(self: object, *args: object) -> None:
        raise KeyboardInterrupt  # as Ctrl-C during the merge

    monkeypatch.setattr(ingest_module._SplitIngest, "_merge", broken)
    with pytest.raises(KeyboardInterrupt):
        _ingest(bags["ros1"], tmp_path / "split", SPLIT)
    store = Store.open(tmp_path / "split", create=True)
    assert store.run_ids() == []
    assert not any((tmp_path / "split" / "staging").iterdir())


def _two_wrench_topics(path: Path, fmt: str) -> Path:
    """Clouds, a 500 Hz wrench and a second, 333 Hz one: their samples interleave in log time."""
    import factories as f

    ros1 = fmt == "ros1"
    ts = f._typestore(ros1)
    items = f._messages(ts, f.make_clouds(50, 20_000), f.make_wrenches(2500, seed=1), ros1)
    items += [(t + 7, "/ft_second", kind, msg)
              for t, _, kind, msg in f._messages(ts, [], f.make_wrenches(2500, seed=2, hz=333.0), ros1)]
    items.sort(key=lambda x: (x[0], x[1]))
    if ros1:
        from rosbags.rosbag1 import Writer as Writer1

        writer: Any = Writer1(path)
    else:
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        writer = Writer2(path, version=9, storage_plugin=StoragePlugin.MCAP)
    with writer as w:
        conns: dict[str, Any] = {}
        for log_ns, topic, kind, msg in items:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, kind, typestore=ts)
            data = ts.serialize_ros1(msg, kind) if ros1 else ts.serialize_cdr(msg, kind)
            w.write(conns[topic], log_ns, data)
    return path


@pytest.mark.parametrize("fmt", ["ros1", "ros2-mcap"])
def test_two_wrench_topics_keep_their_log_time_order_split_or_not(tmp_path: Path, fmt: str) -> None:
    """The wrench rows are in the order they were read, whatever the batch or part they fell in."""
    bag = _two_wrench_topics(tmp_path / ("two.bag" if fmt == "ros1" else "two"), fmt)
    whole, _ = _ingest(bag, tmp_path / "whole", 0)
    split, items = _ingest(bag, tmp_path / "split", SPLIT)
    assert (whole.status, split.status) == ("ingested", "ingested")
    assert whole.n_wrench == split.n_wrench == 5000
    assert len([i for i in items if " part " in i]) >= 2, items  # it was split
    wrench = Store.open(tmp_path / "whole").table("wrench")
    assert wrench.column("log_time_ns").to_pylist() == sorted(wrench.column("log_time_ns").to_pylist())
    assert set(wrench.column("topic").to_pylist()) == {"/ft_sensor/wrench", "/ft_second"}
    _assert_same(tmp_path / "whole", tmp_path / "split")
