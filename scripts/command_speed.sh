#!/usr/bin/env bash
# Whole commands, start to exit, beside their peers on the same files in the same run
# (hyperfine, warm page cache):
#  1. `oscilens track grid` on 1,000 rendered PNG frames (640×480, 24 markers, one
#     camera) beside scripts/grid_opencv.py (OpenCV-Python's version of the papers'
#     tracker, one core); then four cameras at once (four commands side by side).
#  2. `oscilens events info` on a 20 M-event AEDAT 4 file written by dv-processing
#     (made by scripts/events_bench.py) beside dv-processing's own read of it.
#  3. `oscilens dynamics` on 30 markers × 10,000 frames (the synthetic rig's truth.csv)
#     beside scripts/dynamics_scipy.py (the same analysis in NumPy/SciPy), and the
#     difference of their amplitudes, phases and frequency.
#  4. `oscilens track points` on 960 points × 200 frames of the open-hole plate moved by a
#     sub-pixel vibration (scripts/plate_lk.py make), 21 × 21 windows, translation and
#     affine, beside OpenCV's calcOpticalFlowPyrLK with a forward–backward check (same
#     window, 3 levels) on the same PNGs; then the 30,000-point grid of the plate pair.
#
#     scripts/command_speed.sh [OSCILENS_BINARY] [PYTHON_WITH_PEERS]
#
# Needs hyperfine (apt-get install hyperfine) and a Python with opencv-python-headless,
# scipy, numpy and dv-processing.
set -euo pipefail
cd "$(dirname "$0")/.."
bin="$(realpath "${1:-target/release/oscilens}")"
py="${2:-python3}"
dir=/tmp/oscilens-speed
if [ ! -f "$dir/corners.json" ]; then
  "$bin" synth frames --out "$dir" --frames 1000 --cameras 4 --rows 8 > /dev/null
fi
corners() {
  "$py" -c "import json; c = json.load(open('$dir/corners.json'))['cameras']['$1']; print(';'.join(f'{u},{v}' for u, v in c))"
}
track() {
  echo "$bin track grid --rig $dir/rig.json --camera $1 --frames $dir/$1 --corners '$(corners "$1")' --out $dir/tracks_$1.csv"
}
four="$(for c in cam1 cam2 cam3 cam4; do printf '%s > /dev/null 2>&1 & ' "$(track $c)"; done) wait"
hyperfine --warmup 1 --runs 5 \
  -n "oscilens track grid, 1 camera" "$(track cam1)" \
  -n "OpenCV-Python tracker, 1 camera" "$py scripts/grid_opencv.py $dir cam1" \
  -n "oscilens track grid, 4 cameras at once" "$four"
events=/tmp/oscilens-bench/dv_20M.aedat4
if [ -f "$events" ]; then
  hyperfine --warmup 1 --runs 10 \
    -n "oscilens events info" "$bin events info $events" \
    -n "dv-processing read" "$py -c \"import dv_processing as dv
r = dv.io.MonoCameraRecording('$events')
n = 0
while (b := r.getNextEventBatch()) is not None: n += b.size()
print(n)\""
else
  echo "no $events: run scripts/events_bench.py first"
fi
traj=/tmp/oscilens-speed-dynamics
if [ ! -f "$traj/truth.csv" ]; then
  "$bin" synth tracks --out "$traj" --frames 10000 > /dev/null
fi
hyperfine --warmup 1 --runs 5 \
  -n "oscilens dynamics, 30 markers x 10,000 frames" "$bin dynamics --trajectories $traj/truth.csv --rig $traj/rig.json --out $traj/oscilens" \
  -n "NumPy/SciPy script, the same analysis" "$py scripts/dynamics_scipy.py $traj/truth.csv $traj/scipy"
"$py" scripts/dynamics_scipy.py --compare "$traj/oscilens" "$traj/scipy"
plate=/tmp/plate200
if [ ! -f "$plate/points.csv" ]; then
  "$py" scripts/plate_lk.py make ../shared/data/opencorr_2d_dic "$plate"
fi
points() {
  echo "$bin track points --frames $plate --points-file $plate/points.csv --roi 21x21 --shape $1 --fps 1000 --out $plate/oscilens_$1.csv"
}
hyperfine --warmup 1 --runs 3 \
  -n "oscilens track points, 960 points x 200 frames, translation" "$(points translation)" \
  -n "oscilens track points, 960 points x 200 frames, affine" "$(points affine)" \
  -n "OpenCV LK + forward-backward, 3 levels" "$py scripts/plate_lk.py track $plate 21 3"
pair=/tmp/oscilens-plate-pair
mkdir -p "$pair"
ln -sf "$(realpath ../shared/data/opencorr_2d_dic/oht_cfrp_0.bmp)" "$pair/"
ln -sf "$(realpath ../shared/data/opencorr_2d_dic/oht_cfrp_4.bmp)" "$pair/"
hyperfine --warmup 1 --runs 3 \
  -n "oscilens track points, the plate's 30,000-point grid" \
  "$bin track points --frames $pair --grid 30,30,200,600,2 --fps 1 --out $pair/points.csv"
