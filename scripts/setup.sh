#!/usr/bin/env bash
# Set up .venv with the application and its test tools, on a fresh Debian/Ubuntu machine too.
# Idempotent: a second run only checks that everything is installed.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3}

need_apt=()
command -v "$PYTHON" >/dev/null 2>&1 || need_apt+=(python3)
# Open3D's wheel links libusb-1.0 and does not ship it.
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  need_apt+=(libusb-1.0-0)
fi
# evdev (the joystick) compiles against the kernel's input headers and Python's.
command -v gcc >/dev/null 2>&1 || need_apt+=(gcc)
[ -f /usr/include/linux/input.h ] || need_apt+=(linux-libc-dev)
# systemd-analyze: the tests verify systemd/companion.service with it (and its exposure score)
command -v systemd-analyze >/dev/null 2>&1 || need_apt+=(systemd)
if ! "$PYTHON" -c 'import os, sysconfig; assert os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h"))' >/dev/null 2>&1; then
  need_apt+=(python3-dev)
fi
if ! "$PYTHON" -c 'import venv, ensurepip' >/dev/null 2>&1; then
  need_apt+=(python3-venv python3-pip)
fi
if [ ${#need_apt[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "setup: installing ${need_apt[*]} with apt-get"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_apt[@]}"
  else
    echo "setup: missing ${need_apt[*]}; install them (as root: apt-get install ${need_apt[*]})" >&2
    exit 1
  fi
fi

"$PYTHON" - <<'PY'
import sys
if sys.version_info < (3, 10):
    sys.exit(f"setup: Python >= 3.10 is required, found {sys.version.split()[0]}")
PY

[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
.venv/bin/python -m pip install -q --disable-pip-version-check --upgrade pip
.venv/bin/python -m pip install -q --disable-pip-version-check -e '.[test,campaign]'
echo "setup: ready ($(.venv/bin/python --version), companion $(.venv/bin/python -c 'import companion; print(companion.__version__)'))"
