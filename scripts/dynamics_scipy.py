#!/usr/bin/env python3
"""The peer of `oscilens dynamics` for its speed and its numbers: the same analysis of a
trajectories.csv written with NumPy/SciPy as a lab's script would — flat-top amplitude
spectra, Welch PSDs (scipy.signal.welch), the excitation frequency as the strongest
common peak refined by least squares (scipy.optimize.minimize_scalar), and every
marker's sine fit (numpy.linalg.lstsq) — writing spectra.csv, psd.csv and shapes.csv.

    python3 scripts/dynamics_scipy.py TRAJECTORIES.csv OUT_DIR
    python3 scripts/dynamics_scipy.py --compare OSCILENS_REPORT_DIR OUT_DIR

With --compare it prints the largest differences between Oscilens's shapes.csv and
this script's (amplitude relative to the largest, phase in degrees, frequency).
"""
import csv
import os
import sys

import numpy as np
from scipy import optimize, signal


def read_trajectories(path):
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    frames = int(data[:, 0].max()) + 1
    markers = int(data[:, 2].max()) + 1
    t = np.full(frames, np.nan)
    xyz = np.full((frames, markers, 3), np.nan)
    f = data[:, 0].astype(int)
    j = data[:, 2].astype(int)
    t[f] = data[:, 1]
    xyz[f, j] = data[:, 3:6]
    return t, xyz


def sine_fit(t, x, freq):
    t0 = 0.5 * (t[0] + t[-1])
    w = 2 * np.pi * freq * (t - t0)
    m = np.column_stack([np.cos(w), np.sin(w), np.ones_like(w)])
    (a, b, c), res, *_ = np.linalg.lstsq(m, x, rcond=None)
    amp = np.hypot(a, b)
    phase = np.arctan2(-b, a) - 2 * np.pi * freq * t0
    phase = (phase + np.pi) % (2 * np.pi) - np.pi
    rss = float(res[0]) if len(res) else float(np.sum((m @ [a, b, c] - x) ** 2))
    return amp, phase, rss


def analyse(path, out):
    t, xyz = read_trajectories(path)
    n = len(t)
    fs = (n - 1) / (t[-1] - t[0])
    window = signal.get_window("flattop", n)
    hann = signal.get_window("hann", n)
    seg = 1 << int(np.floor(np.log2(max(n // 8, 1))))
    freqs = np.fft.rfftfreq(n, 1 / fs)
    total = np.zeros(len(freqs))
    rows_spectra, rows_psd, series = [], [], []
    for j in range(xyz.shape[1]):
        for a, name in enumerate("xyz"):
            x = xyz[:, j, a]
            if np.isnan(x).any():
                continue
            xd = x - x.mean()
            amp = np.abs(np.fft.rfft(xd * window)) * 2 / window.sum()
            amp[0] /= 2
            if n % 2 == 0:
                amp[-1] /= 2
            total += np.abs(np.fft.rfft(signal.detrend(x) * hann)) * 2 / hann.sum()
            f_psd, psd = signal.welch(x, fs, window="hann", nperseg=seg, noverlap=seg // 2)
            rows_spectra.append((j, name, amp))
            rows_psd.append((j, name, f_psd, psd))
            series.append((j, a, x))
    band = (freqs >= 1.0) & (freqs <= 0.45 * fs)
    k = np.argmax(np.where(band, total, -1))
    strongest = sorted(series, key=lambda s: -np.abs(np.fft.rfft(signal.detrend(s[2]) * hann))[k])[:3]
    half_bin = 0.5 * fs / n
    best = optimize.minimize_scalar(
        lambda f: sum(sine_fit(t, s[2], f)[2] for s in strongest),
        bounds=(freqs[k] - half_bin, freqs[k] + half_bin),
        method="bounded",
        options={"xatol": 1e-9},
    )
    freq = best.x
    os.makedirs(out, exist_ok=True)
    with open(f"{out}/spectra.csv", "w") as fh:
        fh.write("marker,axis,freq_hz,amp_mm\n")
        for j, name, amp in rows_spectra:
            for fr, v in zip(freqs, amp):
                fh.write(f"{j},{name},{fr:.6f},{v:.6e}\n")
    with open(f"{out}/psd.csv", "w") as fh:
        fh.write("marker,axis,freq_hz,psd_mm2_per_hz\n")
        for j, name, f_psd, psd in rows_psd:
            for fr, v in zip(f_psd, psd):
                fh.write(f"{j},{name},{fr:.6f},{v:.6e}\n")
    with open(f"{out}/shapes.csv", "w") as fh:
        fh.write("marker,axis,freq_hz,amp_mm,phase_deg\n")
        for j in range(xyz.shape[1]):
            for a, name in enumerate("xyz"):
                ok = ~np.isnan(xyz[:, j, a])
                if ok.sum() < 4:
                    continue
                amp, phase, _ = sine_fit(t[ok], xyz[ok, j, a], freq)
                fh.write(f"{j},{name},{freq:.9f},{amp:.9e},{np.degrees(phase):.6f}\n")
    print(f"excitation {freq:.6f} Hz, {len(series)} series")


def compare(ours, theirs):
    def load(path):
        return {(r["marker"], r["axis"]): r for r in csv.DictReader(open(path))}

    a, b = load(f"{ours}/shapes.csv"), load(f"{theirs}/shapes.csv")
    largest = max(float(r["amp_mm"]) for r in b.values())
    d_amp = max(abs(float(a[k]["amp_mm"]) - float(b[k]["amp_mm"])) for k in b) / largest
    d_phase = max(
        abs((float(a[k]["phase_deg"]) - float(b[k]["phase_deg"]) + 180) % 360 - 180)
        for k in b
        if float(b[k]["amp_mm"]) > 1e-3 * largest
    )
    d_freq = max(abs(float(a[k]["freq_hz"]) - float(b[k]["freq_hz"])) for k in b)
    print(
        f"Oscilens against NumPy/SciPy: amplitudes within {d_amp:.2e} of the largest, "
        f"phases within {d_phase:.2e} deg (markers above 0.1 % of it), frequency within {d_freq:.2e} Hz"
    )


if __name__ == "__main__":
    if sys.argv[1] == "--compare":
        compare(sys.argv[2], sys.argv[3])
    else:
        analyse(sys.argv[1], sys.argv[2])
