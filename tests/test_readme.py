"""The README's quick start is executable: its commands run as written and succeed."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def quick_start_commands() -> list[str]:
    text = README.read_text()
    section = text[text.index("## Quick start"):]
    block = re.search(r"```bash\n(.*?)```", section, re.S)
    assert block, "the quick start has a bash block"
    lines = [ln.split("  #")[0].strip() for ln in block.group(1).splitlines()]
    return [ln for ln in lines if ln and not ln.startswith("#")]


@pytest.mark.slow
def test_the_readme_quick_start_runs_as_written(tmp_path: Path) -> None:
    commands = quick_start_commands()
    assert len(commands) >= 5
    for line in commands:
        args = shlex.split(line)
        assert args[0] == "workbench"
        res = subprocess.run([sys.executable, "-m", "workbench", *args[1:]], cwd=tmp_path,
                             capture_output=True, text=True, check=False, timeout=300)
        assert res.returncode == 0, f"{line}\n{res.stdout}\n{res.stderr}"
    assert (tmp_path / "frames.csv").stat().st_size > 0
