#!/usr/bin/env bash
# Runs the same jobs with two oscilens binaries (e.g. before and after a restructuring)
# and compares every file they write: the demo, `process` on a files session and on a
# frames session (grid tracking → 3-D → dynamics), and `dynamics` on the written
# trajectories. Wall-clock fields (`seconds`, "solve time") and the folders' own paths
# are left out of the comparison; anything else that differs is listed.
#
#     scripts/same_figures.sh OLD/target/debug/oscilens NEW/target/debug/oscilens
set -u
A=$1
B=$2
W=$(mktemp -d)
run() { # folder binary
  local o=$1 bin=$2
  mkdir -p "$o"
  "$bin" demo --out "$o/demo" >/dev/null 2>&1 || echo "demo failed ($bin)"
  "$bin" synth tracks --out "$o/tracks" --frames 300 >/dev/null 2>&1
  cat >"$o/files_session.json" <<J
{"version": 2, "input": {"kind": "files", "rig": "$o/tracks/rig.json", "tracks": "$o/tracks/tracks2d.csv"}, "results": "$o/files_results"}
J
  "$bin" process "$o/files_session.json" >/dev/null 2>&1 || echo "process (files) failed ($bin)"
  "$bin" dynamics --trajectories "$o/files_results/trajectories.csv" --rig "$o/tracks/rig.json" \
    --out "$o/dynamics_cli" >/dev/null 2>&1 || echo "dynamics failed ($bin)"
  "$bin" synth frames --out "$o/frames" --frames 40 --marker-diameter-mm 3.8 >/dev/null 2>&1
  python3 - "$o" <<'P'
import json, sys
o = sys.argv[1]
c = json.load(open(f"{o}/frames/corners.json"))
cams = [{"camera": k, "frames": f"{o}/frames/{k}", "corners_px": v} for k, v in c["cameras"].items()]
session = {"version": 2, "input": {"kind": "frames", "rig": f"{o}/frames/rig.json", "cameras": cams},
           "results": f"{o}/frames_results"}
json.dump(session, open(f"{o}/frames_session.json", "w"))
P
  "$bin" process "$o/frames_session.json" >/dev/null 2>&1 || echo "process (frames) failed ($bin)"
}
run "$W/a" "$A"
run "$W/b" "$B"
python3 - "$W" <<'P'
import os, re, sys
w = sys.argv[1]
a, b = os.path.join(w, "a"), os.path.join(w, "b")

def text(path, root):
    t = open(path, "rb").read().replace(root.encode(), b"@")
    t = re.sub(rb'"seconds": [0-9.e-]+', b'"seconds": _', t)
    return re.sub(rb"solve time: [0-9.]+ s", b"solve time: _", t)

same, differ = 0, 0
for d, _, names in os.walk(a):
    for n in sorted(names):
        pa = os.path.join(d, n)
        rel = os.path.relpath(pa, a)
        pb = os.path.join(b, rel)
        if not os.path.exists(pb):
            print("only in the first:", rel)
            differ += 1
        elif text(pa, a) == text(pb, b):
            same += 1
        else:
            print("differs:", rel)
            differ += 1
print(f"{same} files the same, {differ} differ")
sys.exit(1 if differ else 0)
P
