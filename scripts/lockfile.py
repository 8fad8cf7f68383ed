"""Read uv.lock with the standard library only (set-up runs this before anything is installed).

    python scripts/lockfile.py version NAME       the locked version of NAME
    python scripts/lockfile.py requirement NAME   a pip requirement line for NAME with every locked hash
    python scripts/lockfile.py count              how many packages the lock pins (the project excluded)
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

LOCK = Path(__file__).resolve().parent.parent / "uv.lock"
PROJECT = "workbench"


def _packages() -> dict[str, dict[str, object]]:
    with LOCK.open("rb") as fh:
        lock = tomllib.load(fh)
    return {str(p["name"]): p for p in lock["package"]}


def _package(name: str) -> dict[str, object]:
    try:
        return _packages()[name]
    except KeyError:
        sys.exit(f"lockfile: {name!r} is not in {LOCK.name}; run `make lock`")


def main(argv: list[str]) -> int:
    if len(argv) == 1 and argv[0] == "count":
        print(sum(1 for name in _packages() if name != PROJECT))
        return 0
    if len(argv) == 2 and argv[0] == "version":
        print(_package(argv[1])["version"])
        return 0
    if len(argv) == 2 and argv[0] == "requirement":
        pkg = _package(argv[1])
        wheels = pkg.get("wheels", [])
        assert isinstance(wheels, list)
        hashes = " ".join(f"--hash={w['hash']}" for w in wheels)
        print(f"{pkg['name']}=={pkg['version']} {hashes}")
        return 0
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
