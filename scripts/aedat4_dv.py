"""AEDAT 4.0 interchange with iniVation's dv-processing, both ways.

1. Oscilens writes: every shared event recording is converted with
   `oscilens events convert` to .aedat4 (LZ4 and zstd) and to CSV; dv-processing
   reads each .aedat4 and its events must equal the CSV's exactly (t, x, y, polarity).
2. dv-processing writes: the events read from the CSV are written by dv-processing's
   MonoCameraWriter; Oscilens exports that file to CSV, which must be the same.

    pip install dv-processing numpy
    python3 scripts/aedat4_dv.py target/release/oscilens ../shared/data/events
"""
import os
import subprocess
import sys
import tempfile

import dv_processing as dv
import numpy as np

oscilens = sys.argv[1] if len(sys.argv) > 1 else "target/release/oscilens"
data = sys.argv[2] if len(sys.argv) > 2 else "../shared/data/events"
tmp = tempfile.mkdtemp(prefix="oscilens-dv-")


def run(*args):
    subprocess.run([oscilens, *args], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def read_csv(path):
    a = np.loadtxt(path, delimiter=",", skiprows=1, dtype=np.int64, ndmin=2)
    return a


def read_dv(path):
    r = dv.io.MonoCameraRecording(path)
    parts = []
    while True:
        b = r.getNextEventBatch()
        if b is None:
            break
        e = b.numpy()
        parts.append(np.stack([e["timestamp"], e["x"], e["y"], e["polarity"]], axis=1).astype(np.int64))
    return r.getEventResolution(), (np.concatenate(parts) if parts else np.zeros((0, 4), np.int64))


failures = 0
for name in sorted(os.listdir(data)):
    src = os.path.join(data, name)
    csv = os.path.join(tmp, name + ".csv")
    run("events", "convert", src, "--out", csv)
    ours = read_csv(csv)
    for compression in ["lz4", "zstd"]:
        out = os.path.join(tmp, f"{name}.{compression}.aedat4")
        run("events", "convert", src, "--out", out, "--compression", compression)
        size, theirs = read_dv(out)
        same = theirs.shape == ours.shape and np.array_equal(theirs, ours)
        failures += not same
        print(f"{name} -> Oscilens AEDAT4 ({compression}) -> dv-processing {dv.__version__}: "
              f"{len(theirs)} events, {size[0]}x{size[1]} px, {'identical' if same else 'DIFFERENT'}")
    # The other way: dv-processing writes, Oscilens reads.
    size = (int(ours[:, 1].max()) + 1, int(ours[:, 2].max()) + 1)
    written = os.path.join(tmp, name + ".dv.aedat4")
    writer = dv.io.MonoCameraWriter(written, dv.io.MonoCameraWriter.EventOnlyConfig("dv", size))
    store = dv.EventStore()
    for t, x, y, p in ours:
        store.push_back(int(t), int(x), int(y), bool(p))
    writer.writeEvents(store)
    del writer
    back = os.path.join(tmp, name + ".dv.csv")
    run("events", "convert", written, "--out", back)
    again = read_csv(back)
    same = again.shape == ours.shape and np.array_equal(again, ours)
    failures += not same
    print(f"{name} -> dv-processing AEDAT4 -> Oscilens: {len(again)} events, {'identical' if same else 'DIFFERENT'}")
print("all identical" if failures == 0 else f"{failures} differences")
sys.exit(1 if failures else 0)
