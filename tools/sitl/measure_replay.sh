#!/usr/bin/env bash
# Fly `sglafollow replay --connect` of a scenario against a fresh SITL and print the replay's summary.
#   usage: tools/sitl/measure_replay.sh SETUP OUT [replay options...]
#   SETUP: ardupilot-gimbal | ardupilot-fixed | px4-sih | px4-sih-gimbal
# Needs ARDUPILOT_SITL (+ ARDUPILOT_SRC) or PX4_SITL (tools/sitl/README.md). The SITL is started from this
# checkout (python -m sim_replay.flights.sitl_process); REPLAY_PYTHONPATH (default: this checkout) chooses the code
# that flies, so an older tree can be measured against the same SITL start. PX4 runs as instance 0
# (system id 1, url udpin:127.0.0.1:14540).
set -euo pipefail
SETUP="${1:?setup: ardupilot-gimbal | ardupilot-fixed | px4-sih | px4-sih-gimbal}"; OUT="${2:?output folder}"; shift 2
ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
PY="${PYTHON:-$HOME/venv/bin/python}"
mkdir -p "$OUT"
case "$SETUP" in
    ardupilot-gimbal) args=(ardupilot --gimbal) ;;
    ardupilot-fixed)  args=(ardupilot) ;;
    px4-sih)          args=(px4 --instance 0) ;;
    px4-sih-gimbal)   args=(px4 --instance 0 --gimbal) ;;
    *) echo "error: unknown setup $SETUP" >&2; exit 2 ;;
esac
PYTHONPATH="$ROOT" "$PY" -m sim_replay.flights.sitl_process "${args[@]}" --workdir "$OUT/sitl" > "$OUT/sitl.txt" 2>&1 &
sitl_pid=$!
trap 'kill "$sitl_pid" 2>/dev/null || true; wait "$sitl_pid" 2>/dev/null || true' EXIT
for _ in $(seq 120); do
    grep -q "SITL running" "$OUT/sitl.txt" && break
    kill -0 "$sitl_pid" 2>/dev/null || { cat "$OUT/sitl.txt" >&2; exit 1; }
    sleep 0.5
done
url="$(sed -n 's/.*url \([^ ]*\) .*/\1/p' "$OUT/sitl.txt" | head -1)"
[ -n "$url" ] || { echo "error: SITL did not start:" >&2; cat "$OUT/sitl.txt" >&2; exit 1; }
echo "$SETUP: $url"
start=$(date +%s)
set +e
# run from OUT: `python -m` puts the current folder first on sys.path, ahead of PYTHONPATH
OUT_ABS="$(cd "$OUT" && pwd)"
(cd "$OUT_ABS" && PYTHONPATH="${REPLAY_PYTHONPATH:-$ROOT}" OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}" \
    timeout "${REPLAY_TIMEOUT_S:-600}" "$PY" -m app.cli replay --connect "$url" --no-video --quiet --out "$OUT_ABS" "$@" \
    > "$OUT_ABS/replay.txt" 2>&1)
rc=$?
set -e
echo "replay exit $rc after $(( $(date +%s) - start )) s"
cat "$OUT/replay.txt"
exit $rc
