"""SciPy's Welch PSD of a stored signal, for core/tests/dynamics_signals.rs:
x[n] = 1.5 sin(2π·37.5 t) + 0.3 cos(2π·120 t + 0.4) + 0.05 sin(0.001 n²) + 0.2, t = n/fs,
fs = 1000 Hz, n = 0…1999, with scipy.signal.welch's defaults for the issue's settings:
window="hann", nperseg=256, noverlap=128, detrend="constant", scaling="density".
Writes core/tests/data/welch/scipy_psd.csv (freq_hz,psd_per_hz).

    python3 scripts/welch_scipy.py
"""
import numpy as np
from scipy import signal

fs = 1000.0
n = np.arange(2000)
t = n / fs
x = 1.5 * np.sin(2 * np.pi * 37.5 * t) + 0.3 * np.cos(2 * np.pi * 120 * t + 0.4) + 0.05 * np.sin(0.001 * n * n) + 0.2
f, p = signal.welch(x, fs, window="hann", nperseg=256, noverlap=128, detrend="constant", scaling="density")
with open("core/tests/data/welch/scipy_psd.csv", "w") as out:
    out.write("freq_hz,psd_per_hz\n")
    for fi, pi in zip(f, p):
        out.write(f"{fi:.17g},{pi:.17g}\n")
import scipy
print(f"scipy {scipy.__version__}: {len(f)} bins written")
