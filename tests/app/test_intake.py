"""The ingest command as one use case: its configs from one file, the batch and how it ended."""

from __future__ import annotations

from pathlib import Path

import pytest
from factories import make_clouds, make_wrenches, write_bag

from workbench.app.intake import ingest_inputs, load_ingest_setup
from workbench.core import ConfigError, UsageError


def test_the_setup_reads_every_table_ingest_needs_unless_features_are_off(tmp_path: Path) -> None:
    cfg = tmp_path / "wb.toml"
    cfg.write_text('[ingest]\ntopics = ["/a"]\n[push]\nsmooth_s = 0.03\n', encoding="utf-8")
    setup = load_ingest_setup(cfg)
    assert setup.ingest.topics == ("/a",)
    assert setup.push is not None
    assert setup.push.smooth_s == 0.03
    assert setup.perception is not None
    assert load_ingest_setup(cfg, topics=["/b", "/c"]).ingest.topics == ("/b", "/c")
    bare = load_ingest_setup(cfg, features=False)
    assert (bare.perception, bare.push) == (None, None)
    with pytest.raises(UsageError, match="study-code"):
        load_ingest_setup(None, profile="nope")
    cfg.write_text("[push]\nsmooth_s = -1.0\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="smooth_s"):
        load_ingest_setup(cfg)
    assert load_ingest_setup(cfg, features=False).push is None  # [push] is not read without features


def test_a_batch_counts_what_was_stored_and_says_how_it_ended(tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    bags.mkdir()
    write_bag(bags / "a.bag", "ros1", make_clouds(1, 50), make_wrenches(20))
    (bags / "broken.bag").write_bytes(b"this is not a bag at all")
    setup = load_ingest_setup(None)
    batch = ingest_inputs([bags], tmp_path / "store", setup)
    assert [r.status for r in batch.results] == ["ingested", "failed"]
    assert (batch.n_stored, batch.n_damaged, batch.outcome) == (1, 0, "failed")
    again = ingest_inputs([bags / "a.bag"], tmp_path / "store", setup)
    assert (again.n_stored, again.outcome) == (1, "ok")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(UsageError, match="no bag files found"):
        ingest_inputs([empty], tmp_path / "store", setup)
