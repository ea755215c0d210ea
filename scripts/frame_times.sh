#!/usr/bin/env bash
# Frame times of the real workbench window under Xvfb: while the worker reconstructs a
# 10,000-frame recording (4 cameras, 30 markers), then in the 3-D view with the camera
# at rest, then while the mouse orbits the view (xdotool drags it). The workbench logs
# one row per frame (OSCILENS_FRAME_STATS, see app/src/gui/frame_stats.rs); this script
# prints the mean, 95th percentile and worst frame time of each phase.
#
# Needs Debian's xvfb and xdotool: apt-get install xvfb xdotool.
set -euo pipefail
cd "$(dirname "$0")/.."
WORK="$(mktemp -d /tmp/oscilens-frames.XXXXXX)"
CSV="$WORK/frames.csv"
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
OSCILENS_FRAME_STATS="$CSV" WGPU_BACKEND="${WGPU_BACKEND:-gl}" \
  ./target/release/oscilens gui "$WORK/session.json" >"$WORK/app.log" 2>&1 &
APP=$!
# Wait for the worker to start and to finish (at most 120 s).
for _ in $(seq 1 240); do
  sleep 0.5
  kill -0 "$APP" || { echo "the workbench exited:"; cat "$WORK/app.log"; exit 1; }
  if [ -f "$CSV" ] && awk -F, '$3 == 1 { b = 1 } b && $3 == 0 { f = 1 } END { exit !f }' "$CSV"; then
    break
  fi
done
sleep 4
# Orbit: drag across the 3-D view for about 6 s.
xdotool mousemove 750 450 mousedown 1
for _ in $(seq 1 120); do
  xdotool mousemove_relative -- 3 0
  sleep 0.05
done
xdotool mouseup 1
sleep 2
kill "$APP"
summary() {
  sort -n | awk -v what="$1" '{ v[NR] = $1; s += $1 }
    END { if (NR == 0) { print what ": no frames"; exit }
          p = v[int(0.95 * (NR - 1)) + 1];
          printf "%s: %d frames, mean %.1f ms, 95th percentile %.1f ms, worst %.1f ms\n",
                 what, NR, s / NR, p, v[NR] }'
}
# The first frames open the window and compile the shaders.
ROWS="$(tail -n +12 "$CSV")"
awk -F, '$3 == 1 { print $2 }' <<<"$ROWS" | summary "while the worker reconstructs"
awk -F, '$3 == 0 && $4 == "3d" && $5 == 0 { print $2 }' <<<"$ROWS" | summary "3-D view, camera at rest"
awk -F, '$3 == 0 && $4 == "3d" && $5 == 1 { print $2 }' <<<"$ROWS" | summary "3-D view, orbiting (mouse drag)"
echo "log: $CSV"
