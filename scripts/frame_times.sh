#!/usr/bin/env bash
# Frame times of the real workbench window under Xvfb while the worker reconstructs a
# 10,000-frame recording (4 cameras, 30 markers) and then shows it in the 3-D view.
# The workbench logs one row per frame (OSCILENS_FRAME_STATS, see
# app/src/gui/frame_stats.rs); this script prints the mean, 95th percentile and worst
# frame time while the worker runs and afterwards.
#
# Needs Debian's xvfb: apt-get install xvfb. Usage: scripts/frame_times.sh [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
RUN_S="${1:-40}"
WORK="$(mktemp -d /tmp/oscilens-frames.XXXXXX)"
cargo build --release -p oscilens
./target/release/oscilens synth tracks --frames 10000 --out "$WORK" >/dev/null
cat >"$WORK/session.json" <<JSON
{
  "version": 1,
  "input": {"kind": "files", "rig": "$WORK/rig.json", "tracks": "$WORK/tracks2d.csv"}
}
JSON
export DISPLAY=:98
Xvfb "$DISPLAY" -screen 0 1280x800x24 >"$WORK/xvfb.log" 2>&1 &
XVFB=$!
trap 'kill $APP $XVFB 2>/dev/null || true' EXIT
sleep 1
OSCILENS_FRAME_STATS="$WORK/frames.csv" WGPU_BACKEND="${WGPU_BACKEND:-gl}" \
  ./target/release/oscilens gui "$WORK/session.json" >"$WORK/app.log" 2>&1 &
APP=$!
sleep "$RUN_S"
kill -0 "$APP" || { echo "the workbench exited:"; cat "$WORK/app.log"; exit 1; }
kill "$APP"
summary() {
  sort -n | awk -v what="$1" '{ v[NR] = $1; s += $1 }
    END { if (NR == 0) { print what ": no frames"; exit }
          p = v[int(0.95 * (NR - 1)) + 1];
          printf "%s: %d frames, mean %.1f ms, 95th percentile %.1f ms, worst %.1f ms\n",
                 what, NR, s / NR, p, v[NR] }'
}
# The first frames open the window and compile the shaders.
tail -n +12 "$WORK/frames.csv" | awk -F, '$3 == 1 { print $2 }' | summary "while the worker reconstructs"
tail -n +12 "$WORK/frames.csv" | awk -F, '$3 == 0 && $4 == "3d" { print $2 }' | summary "3-D view afterwards (camera at rest, cached layer)"
echo "log: $WORK/frames.csv"
