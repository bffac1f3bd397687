#!/usr/bin/env bash
# Install the companion service on the vehicle (NVIDIA Orin, JetPack 6), as root, from a
# checkout. Idempotent: it never overwrites /etc/companion/orin.yaml or the certificates.
#
#   sudo bash scripts/install-vehicle.sh
#
# Then: put the certificates in /etc/companion/tls (docs/vehicle.md, "On the vehicle"), edit
# /etc/companion/orin.yaml, `companion check-config /etc/companion/orin.yaml`, and
# `systemctl start companion`.
#
# For a test: PREFIX, ETC_DIR and UNIT_DIR move the files; NO_SYSTEM=1 skips useradd and
# systemctl.
set -euo pipefail
cd "$(dirname "$0")/.."
PREFIX=${PREFIX:-/opt/companion}
ETC_DIR=${ETC_DIR:-/etc/companion}
UNIT_DIR=${UNIT_DIR:-/etc/systemd/system}
PYTHON=${PYTHON:-python3}

if [ "${NO_SYSTEM:-0}" != 1 ]; then
  [ "$(id -u)" = 0 ] || { echo "install-vehicle: run as root" >&2; exit 1; }
  if ! id companion >/dev/null 2>&1; then
    useradd --system --home-dir /var/lib/companion --no-create-home \
      --shell /usr/sbin/nologin companion
  fi
  usermod -a -G dialout,input companion   # the flight controller's UART, the joystick
  group=companion
else
  group=$(id -gn)
fi

if [ ! -x "$PREFIX/.venv/bin/companion" ]; then
  mkdir -p "$PREFIX"
  "$PYTHON" -m venv "$PREFIX/.venv"
  "$PREFIX/.venv/bin/pip" install -q --upgrade pip
  "$PREFIX/.venv/bin/pip" install -q .
fi
cp README.md "$PREFIX/README.md"
rm -rf "$PREFIX/docs" && cp -R docs "$PREFIX/docs"  # the unit's Documentation=

install -d -m 0750 -g "$group" "$ETC_DIR" "$ETC_DIR/zenoh" "$ETC_DIR/tls"
# The shipped files name /etc/companion; an ETC_DIR elsewhere gets its own paths.
place() {  # place SOURCE DEST: install once, never over an edited file
  [ -f "$2" ] && return 0
  sed "s|/etc/companion|$ETC_DIR|g" "$1" > "$2"
  chmod 0640 "$2"
  chgrp "$group" "$2"
}
place config/orin.yaml "$ETC_DIR/orin.yaml"
for f in config/zenoh/vehicle-*.json5; do
  place "$f" "$ETC_DIR/zenoh/$(basename "$f")"
done
install -d "$UNIT_DIR"
sed "s|/opt/companion/.venv/bin/companion|$PREFIX/.venv/bin/companion|; s|/etc/companion/orin.yaml|$ETC_DIR/orin.yaml|" \
  systemd/companion.service > "$UNIT_DIR/companion.service"
chmod 0644 "$UNIT_DIR/companion.service"

if [ "${NO_SYSTEM:-0}" != 1 ]; then
  systemctl daemon-reload
  systemctl enable companion.service
fi
if "$PREFIX/.venv/bin/companion" check-config "$ETC_DIR/orin.yaml"; then
  echo "install-vehicle: installed; start it with: systemctl start companion"
else
  echo "install-vehicle: installed, but fix $ETC_DIR/orin.yaml before starting" >&2
fi
