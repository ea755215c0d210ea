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
