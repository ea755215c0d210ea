#!/usr/bin/env python3
"""The peer of `oscilens audio-sync` on WAV files: the same two-stage clap alignment in
NumPy/SciPy — the rises of 1 ms energy envelopes correlated over ±max_offset, then the
waveforms, pre-whitened by their least-squares AR(1) coefficient, correlated (FFT)
within ±3 ms of it and the peak refined by a parabola. Prints each file's clock
offset against the first (µs; minus the sound's offset), as `oscilens audio-sync`
does, so the two can be compared and timed on the same files.

    python3 scripts/audio_sync_scipy.py A.wav B.wav … [--seconds 5] [--max-offset-ms 500]
"""
import argparse

import numpy as np
from scipy.io import wavfile
from scipy.signal import correlate


def read(path, seconds):
    rate, x = wavfile.read(path)
    x = x.astype(np.float64)
    if x.ndim > 1:
        x = x.mean(axis=1)
    if np.issubdtype(wavfile.read(path)[1].dtype, np.integer):
        x /= 32768.0
    return rate, x[: int(np.ceil(seconds * rate))]


def rises(x, bin_):
    n = len(x) // bin_
    e = (x[: n * bin_] ** 2).reshape(n, bin_).mean(axis=1)
    return np.maximum(np.diff(e), 0.0)


def whiten(a, b):
    a, b = a - a.mean(), b - b.mean()
    num = np.dot(a[1:], a[:-1]) + np.dot(b[1:], b[:-1])
    den = np.dot(a[:-1], a[:-1]) + np.dot(b[:-1], b[:-1])
    alpha = num / den if den > 0 else 0.0
    return a[1:] - alpha * a[:-1], b[1:] - alpha * b[:-1]


def lag_of(a, b, max_lag):
    """The lag k (samples, |k| ≤ max_lag) maximising Σ a(n)·b(n+k), parabola-refined."""
    c = correlate(b, a, mode="full", method="fft")
    zero = len(a) - 1
    window = c[zero - max_lag: zero + max_lag + 1]
    k = int(np.argmax(window))
    refine = 0.0
    if 0 < k < len(window) - 1:
        l, m, r = window[k - 1], window[k], window[k + 1]
        d = l - 2 * m + r
        if d < 0:
            refine = 0.5 * (l - r) / d
    return k - max_lag + refine


def offset(a, b, rate, max_offset_s):
    bin_ = max(1, round(1e-3 * rate))
    coarse = int(round(lag_of(rises(a, bin_), rises(b, bin_), int(np.ceil(max_offset_s * rate / bin_)))))
    shift = coarse * bin_
    fa, fb = (a, b[shift:]) if shift >= 0 else (a[-shift:], b)
    n = min(len(fa), len(fb))
    wa, wb = whiten(fa[:n], fb[:n])
    fine = lag_of(wa, wb, int(np.ceil(3e-3 * rate)))
    return (shift + fine) / rate


def main():
    p = argparse.ArgumentParser()
    p.add_argument("files", nargs="+")
    p.add_argument("--seconds", type=float, default=5.0)
    p.add_argument("--max-offset-ms", type=float, default=500.0)
    a = p.parse_args()
    rate, ref = read(a.files[0], a.seconds)
    for f in a.files[1:]:
        r, x = read(f, a.seconds)
        assert r == rate, "one sample rate"
        print(f"{f}: clock offset {-1e6 * offset(ref, x, rate, a.max_offset_ms * 1e-3):+.1f} µs")


main()
