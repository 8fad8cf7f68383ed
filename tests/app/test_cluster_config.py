"""Where a command runs: ``--cluster`` wins over ``[cluster] address`` of the config file, a malformed
address is a one-line config error, and without a cluster Dask is never imported."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from factories import make_clouds, make_wrenches, write_bag

from workbench.app.cluster import ClusterConfig, cluster_address, task_key
from workbench.app.configfile import check_config, default_toml
from workbench.core import ConfigError


def _config(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "workbench.toml"
    path.write_text(textwrap.dedent(text))
    return path


def test_the_flag_wins_over_the_config_file(tmp_path: Path) -> None:
    path = _config(tmp_path, '[cluster]\naddress = "tcp://10.0.0.5:8786"\n')
    assert cluster_address(None, path) == "tcp://10.0.0.5:8786"
    assert cluster_address("local:3", path) == "local:3"
    assert cluster_address(None, None) is None
    assert cluster_address(None, _config(tmp_path, "[ingest]\nbatch_rows = 100\n")) is None


@pytest.mark.parametrize("address", ["local:0", "local:two", "10.0.0.5:8786", "tcp://", "http://x:1", ""])
def test_a_malformed_address_is_a_config_error_naming_it(address: str, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="tcp://HOST:PORT") as err:
        cluster_address(address, None)
    assert repr(address) in str(err.value)
    path = _config(tmp_path, f'[cluster]\naddress = "{address}"\n')
    with pytest.raises(ConfigError, match="tcp://HOST:PORT"):
        cluster_address(None, path)


def test_the_cluster_table_is_part_of_the_config_file(tmp_path: Path) -> None:
    assert "[cluster]" in default_toml()
    configs = check_config(_config(tmp_path, '[cluster]\naddress = "local:2"\n'))
    assert configs["cluster"] == ClusterConfig("local:2")
    with pytest.raises(ConfigError, match="adress"):
        check_config(_config(tmp_path, '[cluster]\nadress = "local:2"\n'))


def test_a_task_key_is_the_same_for_the_same_work_and_item() -> None:
    key = task_key("ingest", 3, sorted, Path("/bags/a.mcap"))
    assert key == task_key("ingest", 3, sorted, Path("/bags/a.mcap"))
    assert key != task_key("ingest", 3, sorted, Path("/bags/b.mcap"))
    assert task_key("push events", 0, sorted, "r").startswith("workbench-push_events-000000-")


def test_a_local_ingest_never_imports_dask(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / "a.bag", "ros1", make_clouds(2, 50), make_wrenches(10))
    code = textwrap.dedent(f"""
        import sys
        from workbench.cli import main
        try:
            main(["ingest", {str(bag)!r}, "--store", {str(tmp_path / "store")!r}])
        except SystemExit as done:
            assert done.code == 0, done.code
        loaded = sorted(m for m in sys.modules if m.split(".")[0] in ("dask", "distributed"))
        print("loaded:", loaded)
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "loaded: []"
