"""Peers' event decode rates on the files core/benches/event_readers.rs reads.

Makes /tmp/oscilens-bench/dv_20M.aedat4: the shared EVT 2.0 sample's events repeated
(each copy 50,001 µs after the one before) up to 20 million, written by dv-processing's
MonoCameraWriter with its default LZ4 compression. Then times, best of 3, page cache
warm: dv-processing and `aedat` reading that file and the DVXplorer sample, and
`expelliarmus` reading the shared EVT 2.0 and EVT 3.0 samples.

    pip install dv-processing aedat expelliarmus numpy
    python3 scripts/events_bench.py target/release/oscilens ../shared/data/events
"""
import os
import subprocess
import sys
import time

import aedat
import dv_processing as dv
import expelliarmus
import numpy as np

oscilens = sys.argv[1] if len(sys.argv) > 1 else "target/release/oscilens"
data = sys.argv[2] if len(sys.argv) > 2 else "../shared/data/events"
out_dir = "/tmp/oscilens-bench"
os.makedirs(out_dir, exist_ok=True)
big = os.path.join(out_dir, "dv_20M.aedat4")
TARGET = 20_000_000

if not os.path.isfile(big):
    csv = os.path.join(out_dir, "evt2.csv")
    subprocess.run([oscilens, "events", "convert", os.path.join(data, "prophesee_gen3_640x480.evt2.raw"),
                    "--out", csv], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    base = np.loadtxt(csv, delimiter=",", skiprows=1, dtype=np.int64)
    span = int(base[-1, 0] - base[0, 0]) + 1
    writer = dv.io.MonoCameraWriter(big, dv.io.MonoCameraWriter.EventOnlyConfig("bench", (640, 480)))
    written = 0
    copy = 0
    while written < TARGET:
        store = dv.EventStore()
        rows = base[: TARGET - written]
        shift = copy * span
        for t, x, y, p in rows.tolist():
            store.push_back(t + shift, x, y, bool(p))
        writer.writeEvents(store)
        written += len(rows)
        copy += 1
    del writer
print(f"{big}: {os.path.getsize(big) / 1e6:.1f} MB")


def best(f, repeats=3):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        n = f()
        times.append(time.perf_counter() - t)
    return n, min(times)


def dv_read(path):
    r = dv.io.MonoCameraRecording(path)
    n = 0
    while True:
        b = r.getNextEventBatch()
        if b is None:
            return n
        n += b.size()


def aedat_read(path):
    n = 0
    for packet in aedat.Decoder(path):
        if "events" in packet:
            n += len(packet["events"])
    return n


def report(name, path, f):
    n, s = best(f)
    print(f"{name:14s} {os.path.basename(path):36s} {n:>10d} events {s * 1e3:9.1f} ms {n / s / 1e6:8.1f} M events/s")


for path in [big, os.path.join(data, "dvxplorer_320x240.aedat4")]:
    report("dv-processing", path, lambda: dv_read(path))
    report("aedat", path, lambda: aedat_read(path))
for name, encoding in [("prophesee_gen3_640x480.evt2.raw", "evt2"), ("prophesee_gen4_1280x720.evt3.raw", "evt3")]:
    path = os.path.join(data, name)
    wizard = expelliarmus.Wizard(encoding=encoding)
    report("expelliarmus", path, lambda: len(wizard.read(path)))
