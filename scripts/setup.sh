#!/usr/bin/env bash
# One-time set-up on a fresh Debian machine: system packages, the .venv, the package and its dev tools.
# Idempotent: re-running it only installs what is missing.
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

PYTHON="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv with $($PYTHON --version)"
  "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[dev]"
touch .venv/.installed
echo "setup: ready (.venv/bin/workbench)"
