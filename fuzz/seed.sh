#!/bin/sh
# Seeds each fuzz target's corpus from the shared recordings (the first 64 KiB of
# each file), so the fuzzers start from real headers and packets.
#   sh fuzz/seed.sh ../shared/data
set -e
data=${1:-../shared/data}
here=$(dirname "$0")
for t in aedat4 evt2 evt3 dat photron cine mp4; do mkdir -p "$here/corpus/$t"; done
head -c 65536 "$data/events/dvxplorer_320x240.aedat4" > "$here/corpus/aedat4/dvxplorer"
head -c 65536 "$data/events/prophesee_gen3_640x480.evt2.raw" > "$here/corpus/evt2/gen3"
head -c 65536 "$data/events/prophesee_gen4_1280x720.evt3.raw" > "$here/corpus/evt3/gen4"
cp "$data/events/ncars_sample.dat" "$here/corpus/dat/ncars"
{ cat "$data/pyidi/data_showcase.cih"; printf '\000'; head -c 65536 "$data/pyidi/data_showcase.mraw"; } > "$here/corpus/photron/showcase"
head -c 65536 "$data/pyidi/data_small_cine.cine" > "$here/corpus/cine/small"
cp "$here/../core/tests/data/mp4/"*.mp4 "$here/corpus/mp4/"

# The text readers: what the commands write for a small synthetic rig (with the
# binary OSCILENS names, by default the release build), the lab files of the shared
# data, and small hand-written files of the formats no command writes.
bin=${OSCILENS:-$here/../target/release/oscilens}
work=$(mktemp -d)
for t in trajectories tracks2d points rig session covariance targets reference camera_file opencv pair bal; do
  mkdir -p "$here/corpus/$t"
done
"$bin" synth tracks --out "$work/s" --frames 16 --rows 3 > /dev/null
"$bin" reconstruct --rig "$work/s/rig.json" --tracks "$work/s/tracks2d.csv" --out "$work/r" > /dev/null 2>&1
cp "$work/r/trajectories.csv" "$here/corpus/trajectories/seed-reconstructed"
cp "$work/s/truth.csv" "$here/corpus/trajectories/seed-truth"
cp "$work/s/tracks2d.csv" "$here/corpus/tracks2d/seed-synthetic"
cp "$work/s/rig.json" "$here/corpus/rig/seed-nominal"
cp "$work/s/truth_rig.json" "$here/corpus/rig/seed-posed"
cp "$work/r/covariance.csv" "$here/corpus/covariance/seed-reconstructed"
"$bin" synth boards --out "$work/b" --views 6 > /dev/null
"$bin" calibrate --board chessboard:9x6 --square-mm 25 --out "$work/camera.json" "$work"/b/view_*.png > /dev/null 2>&1
cp "$work/camera.json" "$here/corpus/camera_file/seed-calibrated"
"$bin" synth speckle --out "$work/k" > /dev/null
"$bin" track points --frames "$work/k/left" --points-file "$work/k/picks.csv" --fps 100 --out "$work/points.csv" > /dev/null 2>&1
[ -f "$work/points.csv" ] && head -n 300 "$work/points.csv" > "$here/corpus/points/seed-tracked"
cp "$work/k/picks.csv" "$here/corpus/points/seed-picks"
cp "$here/../core/tests/data/sessions/v1_frames.json" "$here/corpus/session/seed-v1_frames"
cp "$data/opencv_stereo_chessboard/intrinsics.yml" "$here/corpus/opencv/seed-intrinsics"
cp "$data/opencv_stereo_chessboard/calibration.yml" "$here/corpus/opencv/seed-calibration"
cp "$data/opencv_stereo_chessboard/left_intrinsics.yml" "$here/corpus/opencv/seed-left_intrinsics"
cp "$data/opencv_stereo_chessboard/stereo_calib.xml" "$here/corpus/opencv/seed-stereo_calib_xml"
printf 'marker,x_mm,y_mm,z_mm\n0,0,0,0\n1,40,0,0\n2,0,30,0\n3,40,30,5\n' > "$here/corpus/targets/seed-four"
{ echo 't_s,tip_um'; for k in $(seq 0 31); do echo "$k.0e-3,$((k % 7))0.5"; done; } > "$here/corpus/reference/seed-history"
printf 'marker,axis,amp_mm\n28,z,4.16\n29,z,4.20\n' > "$here/corpus/reference/seed-amplitudes"
printf '{"R": [[1,0,0],[0,1,0],[0,0,1]], "t_mm": [100, 0, 5], "residual_mm": 0.01, "sigma_rotation_deg": 0.001, "sigma_translation_mm": [0.01, 0.01, 0.02], "frames": 8, "left_out_frames": [3]}\n' > "$here/corpus/pair/seed-pair"
printf '1 2 2\n0 0 -385.9 387.1\n0 1 38.3 -2.6\n0.0158 -0.0128 -0.0044\n-0.0341 -0.1070 1.5681\n399.75 -3.18e-07 5.88e-13\n-0.6125 0.5718 -1.8470\n0.7\n0.2\n0.1\n' > "$here/corpus/bal/seed-tiny"
rm -rf "$work"
