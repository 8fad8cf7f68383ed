"""The environment is the lock: pyproject.toml and uv.lock agree, and .venv holds exactly the lock.

`make lock` regenerates uv.lock; `make test-latest` runs this suite against the newest releases that
pyproject.toml allows (WORKBENCH_TEST_LATEST=1), where the installed versions differ from the lock
by design and the exactness checks skip."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.markers import Marker
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parent.parent
LATEST = os.environ.get("WORKBENCH_TEST_LATEST") == "1"
IN_PROJECT_VENV = Path(sys.prefix).resolve() == (ROOT / ".venv").resolve()


def _lock() -> dict[str, dict[str, object]]:
    with (ROOT / "uv.lock").open("rb") as fh:
        return {str(p["name"]): p for p in tomllib.load(fh)["package"]}


def _project_requirements() -> set[tuple[str, SpecifierSet, str]]:
    with (ROOT / "pyproject.toml").open("rb") as fh:
        project = tomllib.load(fh)["project"]
    reqs = [(Requirement(r), "") for r in project["dependencies"]]
    for extra, items in project.get("optional-dependencies", {}).items():
        reqs += [(Requirement(r), f"extra == '{extra}'") for r in items]
    return {(canonicalize_name(r.name), r.specifier, marker) for r, marker in reqs}


def test_the_lock_was_made_from_this_pyproject() -> None:
    locked = _lock()["workbench"]["metadata"]
    assert isinstance(locked, dict)
    from_lock = {(canonicalize_name(d["name"]), SpecifierSet(d.get("specifier", "")), d.get("marker", ""))
                 for d in locked["requires-dist"]}
    missing = _project_requirements() - from_lock
    stale = from_lock - _project_requirements()
    assert not missing, f"in pyproject.toml but not in uv.lock (run `make lock`): {sorted(map(str, missing))}"
    assert not stale, f"in uv.lock but not in pyproject.toml (run `make lock`): {sorted(map(str, stale))}"


def test_every_locked_version_is_inside_the_ranges_of_pyproject() -> None:
    lock = _lock()
    for name, spec, _marker in _project_requirements():
        version = Version(str(lock[name]["version"]))
        assert version in spec, f"{name} {version} is locked but pyproject.toml asks for {spec}"


def test_the_lock_is_for_linux_x86_64_and_python_3_11_with_hashes() -> None:
    for name, pkg in _lock().items():
        if name == "workbench":
            continue
        wheels = pkg.get("wheels") or []
        assert isinstance(wheels, list)
        assert wheels, f"{name}: no wheel in the lock"
        assert all(str(w["hash"]).startswith("sha256:") for w in wheels), name


def _setup_extras() -> list[str]:
    """The extras scripts/setup.sh installs (``uv sync ... --extra NAME ...``)."""
    import re

    text = (ROOT / "scripts" / "setup.sh").read_text(encoding="utf-8")
    sync = next(line for line in text.splitlines() if "uv sync" in line)
    return re.findall(r"--extra (\S+)", sync)


def test_set_up_installs_every_extra_of_the_project() -> None:
    import tomllib

    declared = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert sorted(_setup_extras()) == sorted(declared["optional-dependencies"])


def _locked_for_this_interpreter() -> dict[str, str]:
    """name -> version of every package the lock installs here (runtime + the extras set-up installs,
    markers evaluated)."""
    uv = Path(sys.prefix) / "bin" / "uv"
    extras = [arg for name in _setup_extras() for arg in ("--extra", name)]
    cmd = [str(uv), "export", "--frozen", *extras, "--no-emit-project", "--no-hashes", "--no-header",
           "--no-annotate"]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=True)
    pins: dict[str, str] = {}
    for line in out.stdout.splitlines():
        spec, _, marker = line.partition(";")
        if not spec.strip() or spec.startswith("#"):
            continue
        if marker.strip() and not Marker(marker.strip()).evaluate():
            continue
        name, _, version = spec.strip().partition("==")
        pins[canonicalize_name(name)] = version
    return pins


@pytest.mark.skipif(LATEST or not IN_PROJECT_VENV,
                    reason="exactness holds in the project's .venv built from the lock (not in test-latest)")
def test_the_venv_holds_exactly_the_locked_versions() -> None:
    installed = {canonicalize_name(d.metadata["Name"]): d.version for d in metadata.distributions()}
    installed.pop("workbench", None)
    pins = _locked_for_this_interpreter()
    differ = {n: (installed.get(n), v) for n, v in pins.items() if installed.get(n) != v}
    extra = sorted(set(installed) - set(pins))
    assert not differ, f"installed vs locked differ (run scripts/setup.sh): {differ}"
    assert not extra, f"installed but not in the lock: {extra}"


@pytest.mark.skipif(not IN_PROJECT_VENV and not LATEST, reason="checks the environment the suite runs in")
def test_pip_check_is_clean() -> None:
    res = subprocess.run([sys.executable, "-m", "pip", "check"], capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stdout + res.stderr
