#!/usr/bin/env bash
# One-time set-up on a fresh Debian machine: system packages, then .venv with exactly the versions of
# uv.lock (runtime and dev tools, every transitive dependency, checked against the lock's hashes),
# the package itself (editable), and the compiled perception loops (numba's on-disk cache).
# Idempotent: re-running it only installs what is missing or differs from the lock.
set -euo pipefail
cd "$(dirname "$0")/.."

# libusb-1.0-0: Open3D needs it at import; chromium: the browser tests (driven by Playwright with
# executable_path=/usr/bin/chromium: Playwright's own browser download does not work offline);
# poppler-utils: pdftoppm for the report tests.
SYSTEM_PACKAGES=(libusb-1.0-0 libgomp1 chromium poppler-utils)
missing=()
for pkg in "${SYSTEM_PACKAGES[@]}"; do
  dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
done
if [ "${#missing[@]}" -gt 0 ]; then
  if command -v apt-get >/dev/null 2>&1; then
    SUDO=""
    [ "$(id -u)" -eq 0 ] || SUDO="sudo"
    echo "setup: installing system packages: ${missing[*]}"
    $SUDO apt-get update -q >/dev/null
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}" >/dev/null
  else
    echo "setup: warning: no apt-get; please install ${missing[*]} yourself" >&2
  fi
fi

# The lock is for CPython 3.11 on Linux x86-64 (pyproject.toml [tool.uv] environments).
PYTHON="${PYTHON:-}"
if [ -z "$PYTHON" ]; then
  for candidate in python3.11 python3; do
    if command -v "$candidate" >/dev/null 2>&1 \
       && "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
      PYTHON="$candidate"; break
    fi
  done
fi
if [ -z "$PYTHON" ]; then
  echo "setup: error: uv.lock is for Python 3.11; no python3.11 found (set PYTHON=/path/to/python3.11)" >&2
  exit 2
fi
if [ -x .venv/bin/python ] && ! .venv/bin/python -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
  echo "setup: .venv is not Python 3.11; recreating it"
  rm -rf .venv
fi
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv with $($PYTHON --version)"
  "$PYTHON" -m venv .venv
fi

# uv installs the lock; it is itself a locked dev package, so bootstrap exactly that release
# (hash-checked) with pip, then let uv make .venv equal to the lock (removing anything else).
bootstrap="$(mktemp)"
trap 'rm -f "$bootstrap"' EXIT
.venv/bin/python scripts/lockfile.py requirement uv > "$bootstrap"
uv_version="$(.venv/bin/python scripts/lockfile.py version uv)"
if ! .venv/bin/uv --version 2>/dev/null | grep -qx "uv $uv_version.*"; then
  .venv/bin/python -m pip install -q --disable-pip-version-check --no-deps --only-binary :all: \
    --require-hashes -r "$bootstrap"
fi
export UV_PYTHON_DOWNLOADS=never UV_PROJECT_ENVIRONMENT=.venv
# --compile-bytecode: every installed module's .pyc written now. Where PYTHONDONTWRITEBYTECODE is
# set (CI images often do), Python reads .pyc files but never writes them, and each process would
# otherwise compile some 600 modules from source again: about 3 s per command (measured: a 2-bag
# `ingest --jobs 2` 8.6 s -> 3.5 s).
.venv/bin/uv sync --frozen --extra dev --extra cluster --extra rerun --python .venv/bin/python -q --compile-bytecode
.venv/bin/python -m compileall -q workbench >/dev/null

# Compile the perception loops once, into the package's numba cache (workbench/features/__pycache__),
# so that no command pays the 15 to 20 s compile (and no two workers pay it at once).
.venv/bin/python -c 'from workbench.features import load_compiled_kernels; load_compiled_kernels()'
touch .venv/.installed
echo "setup: ready (.venv/bin/workbench; $(.venv/bin/python scripts/lockfile.py count) locked packages)"
