"""SciPy's Butterworth designs as second-order sections, for
core/src/dynamics/butterworth.rs's test: scipy.signal.butter(N, Wn, btype, fs=fs,
output="sos") for a few designs, written with 17 significant digits to
core/tests/data/butter/scipy_sos.csv (design,section,b0,b1,b2,a0,a1,a2).

    python3 scripts/butter_scipy.py
"""
import scipy
from scipy import signal

designs = [
    ("low4_50_1000", 4, 50.0, "lowpass", 1000.0),
    ("low5_120_1000", 5, 120.0, "lowpass", 1000.0),
    ("high3_10_1000", 3, 10.0, "highpass", 1000.0),
    ("high6_200_2000", 6, 200.0, "highpass", 2000.0),
    ("band4_30_45_1000", 4, [30.0, 45.0], "bandpass", 1000.0),
    ("band3_5_200_1600", 3, [5.0, 200.0], "bandpass", 1600.0),
    ("low1_100_1000", 1, 100.0, "lowpass", 1000.0),
    ("band2_1500_1700_10000", 2, [1500.0, 1700.0], "bandpass", 10000.0),
]
with open("core/tests/data/butter/scipy_sos.csv", "w") as out:
    out.write("design,section,b0,b1,b2,a0,a1,a2\n")
    for name, n, wn, btype, fs in designs:
        sos = signal.butter(n, wn, btype, fs=fs, output="sos")
        for i, row in enumerate(sos):
            out.write(f"{name},{i}," + ",".join(f"{v:.17g}" for v in row) + "\n")
print(f"scipy {scipy.__version__}: {len(designs)} designs")
