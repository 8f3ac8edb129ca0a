#!/usr/bin/env bash
# Set up sdeform on a fresh Debian/Ubuntu machine: the system libraries Open3D
# needs (when run as root, or with sudo), a virtual environment in .venv, and
# the package with its test extras. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")"
PACKAGES="libusb-1.0-0 libgl1 libegl1 libgomp1 mesa-vulkan-drivers xvfb xdotool imagemagick x11-utils"
if command -v apt-get >/dev/null 2>&1; then
  missing=$(for p in $PACKAGES; do dpkg -s "$p" >/dev/null 2>&1 || echo "$p"; done)
  if [ -n "$missing" ]; then
    SUDO=""
    [ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null 2>&1 && SUDO="sudo"
    echo "installing system packages: $missing"
    export DEBIAN_FRONTEND=noninteractive
    $SUDO apt-get update -qq
    # shellcheck disable=SC2086
    $SUDO apt-get install -y -qq --no-install-recommends $missing >/dev/null
  fi
fi
PYTHON=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[test]"
echo "sdeform is set up: .venv/bin/sdeform demo"
