#!/usr/bin/env bash
# Starts the workbench as a real window under Xvfb, waits for the demo to finish and
# saves a screenshot of the screen to screenshots/window.png.
#
# Needs Debian's xvfb and imagemagick (for `import`):
#   apt-get install xvfb imagemagick
# wgpu then renders with Mesa's llvmpipe through OpenGL/EGL.
set -euo pipefail
cd "$(dirname "$0")/.."
WAIT_S="${WAIT_S:-20}"
OUT="${1:-screenshots/window.png}"
cargo build --release -p oscilens
export DISPLAY=:97
Xvfb "$DISPLAY" -screen 0 1280x800x24 >/tmp/oscilens-xvfb.log 2>&1 &
XVFB=$!
trap 'kill $APP $XVFB 2>/dev/null || true' EXIT
sleep 1
# The window backend (winit) is chosen by WINIT_UNIX_BACKEND=x11 when Wayland is absent.
WGPU_BACKEND="${WGPU_BACKEND:-gl}" ./target/release/oscilens >/tmp/oscilens-window.log 2>&1 &
APP=$!
sleep "$WAIT_S"
kill -0 "$APP" || { echo "the workbench exited:"; cat /tmp/oscilens-window.log; exit 1; }
import -window root "$OUT"
echo "saved $OUT"
