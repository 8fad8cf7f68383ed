#!/usr/bin/env bash
# `make test-latest`: the whole suite (ruff, mypy, import-linter, pytest) in a throwaway virtualenv
# holding the newest releases that pyproject.toml allows, ignoring uv.lock, so that the next drift of
# the registry is seen here before a user sees it. Needs the registry's current state, so it is not
# part of CI. Keep the venv with KEEP=1 (its path is printed).
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/uv ] || bash scripts/setup.sh
venv="$(mktemp -d /tmp/workbench-latest.XXXXXX)"
[ "${KEEP:-0}" = 1 ] || trap 'rm -rf "$venv"' EXIT
export UV_PYTHON_DOWNLOADS=never
.venv/bin/uv venv -q --python "$(.venv/bin/python -c 'import sys; print(sys.executable)')" "$venv"
# --refresh: ask the registry again instead of trusting uv's cached view of it.
.venv/bin/uv pip install -q --refresh --python "$venv/bin/python" --resolution highest -e ".[dev]"
echo "test-latest: $venv holds:"
.venv/bin/uv pip list --python "$venv/bin/python" --format freeze | sed 's/^/  /'
# Own numba cache, so that other numba releases do not overwrite the project's compiled loops.
export NUMBA_CACHE_DIR="$venv/numba-cache" WORKBENCH_TEST_LATEST=1
"$venv/bin/ruff" check workbench tests bench scripts
"$venv/bin/mypy"
"$venv/bin/lint-imports"
"$venv/bin/python" -m pytest -n 2 --dist loadfile "$@"
