#!/usr/bin/env bash
# Build PX4 SITL (main at 02e73e3b6f, 2026-03) with the SIH quadrotor from public source held in
# local bare git mirrors.
#   usage: tools/sitl/build_px4.sh [MIRRORS] [OUT]     (defaults /work/.mirror and ~/sitl)
# Result: OUT/px4/build/px4_sitl_default (bin/px4, rootfs/) ; python venv OUT/venv-px4.
# Commits and submodules: ../shared/sitl/README.md. Runs with nice -n 5 and -j2 (override JOBS).
MIRRORS="${1:-/work/.mirror}"; OUT="${2:-$HOME/sitl}"; JOBS="${JOBS:-2}"
source "$(dirname "$0")/common.sh"
SRC="$OUT/px4"; VENV="$OUT/venv-px4"
mkdir -p "$OUT"
start=$(date +%s)

for r in UM-iRaL/PX4-Autopilot-2026 mavlink/mavlink ArduPilot/pymavlink mavlink/libevents \
         PX4/PX4-GPSDrivers PX4/heatshrink; do
    mirror_dir "$r" >/dev/null
done

echo "== source"
checkout_present UM-iRaL/PX4-Autopilot-2026 02e73e3b6f "$SRC"
checkout_present mavlink/mavlink      51a47ee9 "$SRC/src/modules/mavlink/mavlink"
checkout_present ArduPilot/pymavlink  5977f445 "$SRC/src/modules/mavlink/mavlink/pymavlink"
checkout_present mavlink/libevents    9ef591c4 "$SRC/src/lib/events/libevents"
checkout_present PX4/PX4-GPSDrivers   5ed844c3 "$SRC/src/drivers/gps/devices"
checkout_present PX4/heatshrink       052e6de7 "$SRC/src/lib/heatshrink/heatshrink"

# The gyro FFT module needs arm_common_tables.c (absent from the public copy); the uXRCE-DDS
# client needs a submodule this build does not carry. Neither is used by SIH.
board="$SRC/boards/px4/sitl/default.px4board"
for opt in CONFIG_MODULES_GYRO_FFT CONFIG_MODULES_UXRCE_DDS_CLIENT; do
    if grep -q "^$opt=" "$board"; then sed -i "s/^$opt=.*/$opt=n/" "$board"; else echo "$opt=n" >> "$board"; fi
done
grep -E 'CONFIG_MODULES_(GYRO_FFT|UXRCE_DDS_CLIENT)=' "$board"

echo "== python venv $VENV"
make_venv "$VENV" empy==3.3.4 kconfiglib jinja2 pyros-genmsg packaging jsonschema future pyyaml \
    numpy toml lxml pymavlink psutil pyserial
[ "${SITL_SOURCE_ONLY:-0}" = 1 ] && { echo "== source and venv ready (SITL_SOURCE_ONLY=1)"; exit 0; }

echo "== build (nice -n 5, -j$JOBS)"
cd "$SRC"
export PATH="$VENV/bin:$PATH"
GIT_SUBMODULES_ARE_EVIL=1 nice -n 5 make px4_sitl_default -j"$JOBS"
bin="$SRC/build/px4_sitl_default/bin/px4"
[ -x "$bin" ] || die "build finished but $bin is missing"
echo "== done in $(( $(date +%s) - start )) s"
echo "PX4_SITL=$SRC/build/px4_sitl_default"
