#!/usr/bin/env python3
"""Reads an Oscilens report.uff with pyuff (a peer reader) and checks it against the
report's CSV files: dataset 15 holds one node per marker at shapes.csv's mean position,
dataset 58 a time history and an amplitude spectrum per marker and axis whose values
equal spectra.csv's.

    python3 scripts/uff_pyuff.py REPORT_DIR      (pip install pyuff numpy)
"""
import csv
import sys

import numpy as np
import pyuff


def main(report):
    uff = pyuff.UFF(f"{report}/report.uff")
    types = list(uff.get_set_types())
    sets = uff.read_sets()
    nodes = [s for s in sets if s["type"] == 15]
    functions = [s for s in sets if s["type"] == 58]
    print(f"datasets: {len(types)} ({types.count(15)} × 15, {types.count(58)} × 58)")
    assert len(nodes) == 1, "one dataset 15"
    n = nodes[0]
    rest = {}
    for row in csv.DictReader(open(f"{report}/shapes.csv")):
        rest[int(row["marker"])] = (float(row["x_mm"]), float(row["y_mm"]))
    worst_node = 0.0
    for label, x, y in zip(n["node_nums"], n["x"], n["y"]):
        mx, my = rest[int(label) - 1]
        worst_node = max(worst_node, abs(x - mx), abs(y - my))
    print(f"dataset 15: {len(n['node_nums'])} nodes, largest position difference {worst_node:.2e} mm")
    assert worst_node < 1e-3
    spectra = {}
    for row in csv.DictReader(open(f"{report}/spectra.csv")):
        key = (int(row["marker"]), "xyz".index(row["axis"]) + 1)
        spectra.setdefault(key, []).append(float(row["amp_mm"]))
    time_sets = [f for f in functions if f["func_type"] == 1]
    spectrum_sets = [f for f in functions if f["func_type"] == 12]
    worst = 0.0
    for f in spectrum_sets:
        key = (int(f["rsp_node"]) - 1, int(f["rsp_dir"]))
        ours = np.array(spectra[key])
        theirs = np.real(np.asarray(f["data"]))
        assert len(ours) == len(theirs), (key, len(ours), len(theirs))
        worst = max(worst, float(np.max(np.abs(ours - theirs) / (np.max(ours) + 1e-300))))
    t = time_sets[0]
    print(
        f"dataset 58: {len(time_sets)} time histories ({len(t['data'])} samples, "
        f"dt {t['x'][1] - t['x'][0]:.6f} s), {len(spectrum_sets)} spectra; "
        f"largest spectrum difference from spectra.csv {worst:.2e} of its peak"
    )
    assert len(time_sets) == len(spectrum_sets) == len(spectra)
    assert worst < 1e-5
    print("pyuff reads report.uff: OK")


if __name__ == "__main__":
    main(sys.argv[1])
