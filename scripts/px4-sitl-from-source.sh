#!/usr/bin/env bash
# Lay out a PX4 SITL build for the flight tests and `companion sim --autopilot px4`:
#   scripts/px4-sitl-from-source.sh PX4_AUTOPILOT_DIR DEST
# PX4_AUTOPILOT_DIR: a PX4-Autopilot checkout built with `make px4_sitl_default` (upstream
#   main; the SIH quadrotor needs no Gazebo). DEST gets bin/px4, bin/px4-client, etc/,
#   px4-commands.txt and run-sih.sh; then `export COMPANION_PX4_SITL=DEST`.
set -euo pipefail
src=${1:?usage: px4-sitl-from-source.sh PX4_AUTOPILOT_DIR DEST}
dest=${2:?usage: px4-sitl-from-source.sh PX4_AUTOPILOT_DIR DEST}
build="$src/build/px4_sitl_default"
for f in bin/px4 bin/px4-alias.sh etc/init.d-posix/rcS; do
  [ -e "$build/$f" ] || { echo "no $build/$f: run 'make px4_sitl_default' in $src" >&2; exit 1; }
done
mkdir -p "$dest/bin"
dest=$(cd "$dest" && pwd)
cp "$build/bin/px4" "$dest/bin/px4"
cp "$build/bin/px4-alias.sh" "$dest/bin/px4-alias.sh"
rm -rf "$dest/etc" && cp -R "$build/etc" "$dest/etc"
# PX4's startup script calls its modules as px4-<module>: the names the build made.
(cd "$build/bin" && ls px4-* | grep -v '^px4-alias.sh$') > "$dest/px4-commands.txt"
cat > "$dest/bin/px4-client" <<'CLIENT'
#!/usr/bin/env bash
# px4-client INSTANCE MODULE [ARGS...]: a PX4 shell command to a running instance.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
instance=${1:?usage: px4-client INSTANCE MODULE [ARGS...]}
module=${2:?usage: px4-client INSTANCE MODULE [ARGS...]}
shift 2
exec -a "px4-$module" "$here/px4" --instance "$instance" "$@"
CLIENT
cat > "$dest/run-sih.sh" <<'RUN'
#!/usr/bin/env bash
# run-sih.sh WORK_DIR [INSTANCE] [AIRFRAME]: PX4 SITL with the SIH quadrotor, in the foreground.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
work=${1:?usage: run-sih.sh WORK_DIR [INSTANCE] [AIRFRAME]}
instance=${2:-0}
mkdir -p "$work" && work=$(cd "$work" && pwd)
[ -d "$work/etc" ] || { cp -R "$here/etc" "$work/etc" && chmod -R u+w "$work/etc"; }
rm -rf "$work/bin" && mkdir -p "$work/bin"
ln -s "$here/bin/px4" "$work/bin/px4"
cp "$here/bin/px4-alias.sh" "$work/bin/px4-alias.sh"
while read -r name; do ln -s px4 "$work/bin/$name"; done <"$here/px4-commands.txt"
cd "$work"
export PX4_SIM_MODEL=${3:-sihsim_quadx} PX4_SIMULATOR=sihsim PATH="$work/bin:$PATH"
exec "$work/bin/px4" -d -i "$instance" -w "$work" "$work"
RUN
chmod +x "$dest/bin/px4-client" "$dest/run-sih.sh"
echo "PX4 SITL laid out in $dest: export COMPANION_PX4_SITL=$dest"
