"""Decompression bombs (issue 13, item 4): a 14 KB file whose chunk declares or inflates to 400 MB is
a damaged chunk, not an out-of-memory. ``workbench ingest`` runs in a subprocess: it exits 3
(damaged), names the file and the reason in one warning line, reads the intact chunk after the bomb,
and its peak memory stays under 200 MB (about 180 MB of it is the interpreter and its imports)."""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from bombs import MB, write_mcap_bomb, write_ros1_bomb, write_rosbag2_message_bomb

WORKBENCH = Path(sys.executable).parent / "workbench"
PEAK_LIMIT_MB = 200
EXIT_DAMAGED = 3

_LIMIT = r"more than the 256\.0 MiB limit \(raise it with WORKBENCH_MAX_DECOMPRESSED_MIB=N \(MiB\)\)"
_DECLARES = r"data declares 400\.0 MiB uncompressed, " + _LIMIT
_READ = r"; 1 of its messages read"

BOMBS: dict[str, tuple[Callable[[Path], Path], str, int]] = {
    # name: (factory, warning pattern, wrench messages read)
    "mcap-zstd-declares-400MB": (
        lambda p: write_mcap_bomb(p / "bomb.mcap", declared=400 * MB, inflated=400 * MB),
        rf"bomb\.mcap: chunk at offset \d+ is damaged \(zstd {_DECLARES}\)",
        1),
    "mcap-streamed-zstd-declares-400MB-no-summary": (
        lambda p: write_mcap_bomb(p / "bomb.mcap", declared=400 * MB, inflated=400 * MB, content_size=False,
                                  summary=False),
        rf"bomb\.mcap: chunk at offset \d+ is damaged \(zstd {_DECLARES}\)",
        1),
    "mcap-streamed-zstd-inflates-past-declared": (
        lambda p: write_mcap_bomb(p / "bomb.mcap", declared=200, inflated=400 * MB, content_size=False),
        r"bomb\.mcap: chunk at offset \d+ is damaged \(zstd data inflates past its declared 200 bytes\); "
        r"1 messages recovered",
        2),
    "mcap-lz4-inflates-past-declared": (
        lambda p: write_mcap_bomb(p / "bomb.mcap", declared=200, inflated=400 * MB, codec="lz4"),
        r"bomb\.mcap: chunk at offset \d+ is damaged \(lz4 data inflates past its declared 200 bytes\)",
        2),
    "ros1-bz2-inflates-past-declared": (
        lambda p: write_ros1_bomb(p / "bomb.bag", codec="bz2", inflated=400 * MB),
        r"bomb\.bag: chunk at offset \d+: bz2 data inflates past its declared \d+ bytes" + _READ,
        2),
    "ros1-lz4-inflates-past-declared": (
        lambda p: write_ros1_bomb(p / "bomb.bag", codec="lz4", inflated=400 * MB),
        r"bomb\.bag: chunk at offset \d+: lz4 data inflates past its declared \d+ bytes" + _READ,
        2),
    "ros1-bz2-declares-400MB": (
        lambda p: write_ros1_bomb(p / "bomb.bag", codec="bz2", inflated=400 * MB, declared=400 * MB),
        rf"bomb\.bag: chunk at offset \d+: bz2 {_DECLARES}; 0 of its messages read",
        1),
    "rosbag2-message-zstd-declares-400MB": (
        lambda p: write_rosbag2_message_bomb(p / "bomb", inflated=400 * MB),
        r"bomb: topic /ft_sensor/wrench: payloads skipped \(zstd frame declares 400\.0 MiB uncompressed, "
        r"more than the 256\.0 MiB limit",
        1),
}


_PEAK = ("import atexit, os\n"
         "def _peak():\n"
         "    for line in open('/proc/self/status'):\n"
         "        if line.startswith('VmHWM:'):\n"
         "            open(os.environ['WORKBENCH_PEAK_FILE'], 'w').write(line.split()[1])\n"
         "atexit.register(_peak)\n")


def _run(argv: list[str], out: Path) -> tuple[int, str, float]:
    """(exit status, stdout + stderr, peak RSS in MB) of ``argv``, a workbench command line.

    The peak is the command's own memory high-water mark (VmHWM, read as it exits): the rusage of a
    child counts the memory of the process it was forked from (here pytest) as well."""
    peak_file = out.with_suffix(".peak")
    if argv[0] == str(WORKBENCH):
        argv = [sys.executable, "-c", "from workbench.cli import main; main()", *argv[1:]]
    script = argv[2]
    argv = [argv[0], "-c", _PEAK + script, *argv[3:]]
    with out.open("wb") as sink:
        pid = os.posix_spawn(argv[0], argv, {**os.environ, "WORKBENCH_PEAK_FILE": str(peak_file)},
                             file_actions=[(os.POSIX_SPAWN_DUP2, sink.fileno(), 1),
                                           (os.POSIX_SPAWN_DUP2, sink.fileno(), 2)])
        _pid, status, _usage = os.wait4(pid, 0)
    return os.waitstatus_to_exitcode(status), out.read_text(), int(peak_file.read_text()) / 1024


@pytest.mark.parametrize("name", BOMBS)
def test_a_decompression_bomb_is_a_damaged_chunk_not_an_out_of_memory(tmp_path: Path, name: str) -> None:
    factory, warning, n_wrench = BOMBS[name]
    bag = factory(tmp_path)
    if bag.is_file():
        assert bag.stat().st_size < 2 * MB
    code, output, peak_mb = _run([str(WORKBENCH), "ingest", str(bag), "--store", str(tmp_path / "store"),
                                  "--no-features"], tmp_path / "out.txt")
    assert code == EXIT_DAMAGED, output
    assert peak_mb < PEAK_LIMIT_MB, f"peak RSS {peak_mb:.0f} MB\n{output}"
    lines = output.splitlines()
    assert lines[0].startswith(f"DAMAGED  {bag}"), output
    assert f"wrench={n_wrench} " in lines[0], output
    [line] = [line for line in lines if line.strip().startswith("warning:")]
    assert re.search(warning, line), line


def test_a_streamed_payload_without_a_declared_size_stops_at_the_configured_ceiling(tmp_path: Path) -> None:
    """Nothing declares the size of a streamed per-message zstd frame: the ceiling alone bounds it,
    and memory follows the ceiling (here lowered to 16 MiB, as a config key would set it)."""
    bag = write_rosbag2_message_bomb(tmp_path / "bomb", inflated=400 * MB, content_size=False)
    script = ("import sys; import workbench.io.compression as c; c.MAX_DECOMPRESSED_BYTES = 16 << 20; "
              "from workbench.cli import main; sys.argv[0] = 'workbench'; main()")
    code, output, peak_mb = _run([sys.executable, "-c", script, "ingest", str(bag), "--store",
                                  str(tmp_path / "store"), "--no-features"], tmp_path / "out.txt")
    assert code == EXIT_DAMAGED, output
    assert peak_mb < PEAK_LIMIT_MB, f"peak RSS {peak_mb:.0f} MB\n{output}"
    assert "payloads skipped (zstd data inflates past the 16.0 MiB limit" in output
    assert "wrench=1 " in output


def test_the_ceiling_is_set_for_a_whole_command_by_an_environment_variable(tmp_path: Path) -> None:
    bag = write_rosbag2_message_bomb(tmp_path / "bomb", inflated=400 * MB, content_size=False)
    os.environ["WORKBENCH_MAX_DECOMPRESSED_MIB"] = "16"
    try:
        code, output, peak_mb = _run([str(WORKBENCH), "ingest", str(bag), "--store", str(tmp_path / "store"),
                                      "--no-features"], tmp_path / "out.txt")
        assert code == EXIT_DAMAGED, output
        assert peak_mb < PEAK_LIMIT_MB, f"peak RSS {peak_mb:.0f} MB\n{output}"
        assert "16.0 MiB" in output
        os.environ["WORKBENCH_MAX_DECOMPRESSED_MIB"] = "lots"
        code, output, _ = _run([str(WORKBENCH), "ingest", str(bag), "--store", str(tmp_path / "s2"),
                                "--no-features"], tmp_path / "out2.txt")
        assert "WORKBENCH_MAX_DECOMPRESSED_MIB must be a positive number" in output
        assert "Traceback" not in output
    finally:
        del os.environ["WORKBENCH_MAX_DECOMPRESSED_MIB"]
