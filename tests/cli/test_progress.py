"""Live feedback: piped, each bag's line is flushed as the bag is stored; in a terminal, Rich bars on
standard error with the same lines above them; commands without lines of their own (push-events,
replay, the report) list each item as it is done."""

from __future__ import annotations

import os
import pty
import select
import subprocess
import sys
import time
from pathlib import Path

import pytest
from factories import make_clouds, make_wrenches, write_bag

from workbench.core.progress import listening, task

_BAR = "\u2501"  # the heavy horizontal line Rich draws its bars with


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("progress") / "bags"
    folder.mkdir()
    for i in range(4):
        write_bag(folder / f"bag{i}.mcap", "mcap-ros2", make_clouds(3, 3000, seed=i),
                  make_wrenches(200, seed=i))
    return folder


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "WORKBENCH_PROGRESS"}
    return {**env, **extra}


def _workbench(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "workbench", *args], capture_output=True, text=True,
                          env=_env(), timeout=300, check=False)


def test_piped_ingest_prints_each_bags_line_as_that_bag_is_stored(tmp_path: Path, bags: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "workbench", "ingest", str(bags), "--store",
                             str(tmp_path / "store")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=_env())
    assert proc.stdout is not None
    arrived = [(time.monotonic(), line) for line in proc.stdout]
    proc.wait(timeout=300)
    end = time.monotonic()
    assert proc.returncode == 0, proc.stderr.read() if proc.stderr else ""
    ok = [(t, ln) for t, ln in arrived if ln.startswith("ok")]
    assert [ln.split()[1].rsplit("/", 1)[-1] for _, ln in ok] == [f"bag{i}.mcap" for i in range(4)]
    # Buffered output would arrive all at once at exit; flushed lines arrive while the other
    # bags are still being read (each takes a good fraction of a second).
    assert end - ok[0][0] > 0.2, [round(end - t, 3) for t, _ in ok]
    assert ok[-1][0] - ok[0][0] > 0.1
    assert _BAR not in "".join(ln for _, ln in arrived)  # no bar drawn into a pipe


def _run_in_terminal(argv: list[str], env: dict[str, str]) -> tuple[int, str]:
    """Run ``argv`` with standard output and error on a pseudo-terminal; return its status and text."""
    leader, follower = pty.openpty()
    proc = subprocess.Popen(argv, stdin=follower, stdout=follower, stderr=follower, env=env, close_fds=True)
    os.close(follower)
    chunks: list[bytes] = []
    while True:
        ready, _, _ = select.select([leader], [], [], 300)
        if not ready:
            proc.kill()
            break
        try:
            data = os.read(leader, 65536)
        except OSError:  # the follower closed: the command is done
            break
        if not data:
            break
        chunks.append(data)
    os.close(leader)
    return proc.wait(timeout=60), b"".join(chunks).decode("utf-8", "replace")


def test_in_a_terminal_ingest_draws_a_bar_and_still_prints_every_line(tmp_path: Path, bags: Path) -> None:
    argv = [sys.executable, "-m", "workbench", "ingest", str(bags), "--store", str(tmp_path / "s")]
    env = _env(TERM="xterm-256color", COLUMNS="120")
    status, text = _run_in_terminal(argv, env)
    assert status == 0, text
    assert _BAR in text
    assert "ingest" in text
    assert "4/4" in text
    assert text.count("ok       ") == 4
    assert "push events" not in text  # a task inside the bag's own work is not a bar of its own
    _, plain = _run_in_terminal([*argv[:-1], str(tmp_path / "s2")], {**env, "WORKBENCH_PROGRESS": "0"})
    assert _BAR not in plain
    assert plain.count("ok       ") == 4


def test_push_events_and_replay_list_each_run_as_it_is_done(tmp_path: Path, bags: Path) -> None:
    store = tmp_path / "store"
    _workbench("ingest", str(bags), "--store", str(store))
    res = _workbench("push-events", "--store", str(store), "--force")
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("push events")]
    assert [ln.split()[2] for ln in lines] == [f"{i}/4" for i in range(1, 5)], res.stdout + res.stderr
    assert sorted(ln.split()[3] for ln in lines) == [f"bag{i}.mcap" for i in range(4)]
    replay = _workbench("replay", "bag0", "bag1", "--store", str(store))
    lines = [ln for ln in replay.stdout.splitlines() if ln.startswith("replay")]
    assert [ln.split()[1] for ln in lines] == ["1/2", "2/2"], replay.stdout + replay.stderr
    assert sorted(ln.split()[2] for ln in lines) == ["bag0.mcap", "bag1.mcap"]


def test_a_task_tells_its_listener_and_costs_nothing_without_one() -> None:
    with task("nothing", 3) as advance:
        advance("ignored")  # no listener: no error, no output

    heard: list[tuple[str, object]] = []

    class Ear:
        def begin(self, what: str, total: int | None) -> None:
            heard.append(("begin", (what, total)))

        def advance(self, item: str) -> None:
            heard.append(("advance", item))

        def end(self) -> None:
            heard.append(("end", None))

    def ingest_two() -> None:
        with task("ingest", 2) as advance:
            advance("a.bag ok")
            raise RuntimeError("the second bag broke the command")

    with listening(Ear()), pytest.raises(RuntimeError):
        ingest_two()
    assert heard == [("begin", ("ingest", 2)), ("advance", "a.bag ok"), ("end", None)]
