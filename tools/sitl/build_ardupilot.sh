#!/usr/bin/env bash
# Build ArduPilot Copter SITL (4.7.0-dev) from public source held in local bare git mirrors.
#   usage: tools/sitl/build_ardupilot.sh [MIRRORS] [OUT]     (defaults /work/.mirror and ~/sitl)
# Result: OUT/ardupilot/build/sitl/bin/arducopter ; python venv OUT/venv-ardupilot.
# Commits and submodules: ../shared/sitl/README.md. Runs with nice -n 5 and -j2 (override JOBS).
MIRRORS="${1:-/work/.mirror}"; OUT="${2:-$HOME/sitl}"; JOBS="${JOBS:-2}"
source "$(dirname "$0")/common.sh"
SRC="$OUT/ardupilot"; VENV="$OUT/venv-ardupilot"
mkdir -p "$OUT"
start=$(date +%s)

# Check every mirror first so a missing one fails before any work.
for r in blitzy-public-samples/ardupilot-blitzy ArduPilot/waf ArduPilot/mavlink dronecan/DSDL \
         dronecan/dronecan_dsdlc dronecan/libcanard dronecan/pydronecan ArduPilot/littlefs lwip-tcpip/lwip; do
    mirror_dir "$r" >/dev/null
done

echo "== source"
checkout_present blitzy-public-samples/ardupilot-blitzy 2598e9d4b2 "$SRC"
checkout_present ArduPilot/waf               35eadbb6 "$SRC/modules/waf"
checkout_present ArduPilot/mavlink           4924617b "$SRC/modules/mavlink"
checkout_present dronecan/DSDL               04e0e818 "$SRC/modules/DroneCAN/DSDL"
checkout_present dronecan/dronecan_dsdlc     bd912471 "$SRC/modules/DroneCAN/dronecan_dsdlc"
checkout_present dronecan/libcanard          601ed354 "$SRC/modules/DroneCAN/libcanard"
checkout_present dronecan/pydronecan         7aec196d "$SRC/modules/DroneCAN/pydronecan"
# littlefs: the superproject's pin d01280e6 fails with -Werror=unused-variable; 34be692a builds.
checkout_present ArduPilot/littlefs          34be692a "$SRC/modules/littlefs"
checkout_present lwip-tcpip/lwip             0a0452b2 "$SRC/modules/lwip"

echo "== python venv $VENV"
make_venv "$VENV" empy==3.3.4 pexpect future pymavlink dronecan setuptools numpy

echo "== build (nice -n 5, -j$JOBS)"
cd "$SRC"
export PATH="$VENV/bin:$PATH"
nice -n 5 python ./waf configure --board sitl --no-submodule-update
nice -n 5 python ./waf copter --no-submodule-update -j"$JOBS"
bin="$SRC/build/sitl/bin/arducopter"
[ -x "$bin" ] || die "build finished but $bin is missing"
echo "== done in $(( $(date +%s) - start )) s"
echo "ARDUPILOT_SITL=$bin"
echo "ARDUPILOT_SRC=$SRC"
