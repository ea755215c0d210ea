"""AVI frames: Oscilens against OpenCV on files OpenCV writes (MJPEG and uncompressed).

Writes a 64-frame 320×240 moving-disc clip with cv2.VideoWriter as MJPEG and as
raw AVI (OpenCV writes I420), exports both with `oscilens video export`, and compares the
grey levels with OpenCV's own decode (cv2.cvtColor BGR→GRAY): prints the largest and
RMS difference (grey levels) and the frame counts and rates.

    pip install opencv-python-headless numpy
    python3 scripts/avi_opencv.py target/release/oscilens
"""
import json
import os
import subprocess
import sys
import tempfile

import cv2
import numpy as np

oscilens = sys.argv[1] if len(sys.argv) > 1 else "target/release/oscilens"
tmp = tempfile.mkdtemp(prefix="oscilens-avi-")
worst = 0.0
for name, fourcc in [("mjpg", "MJPG"), ("raw", None)]:
    path = os.path.join(tmp, f"{name}.avi")
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*fourcc) if fourcc else 0, 25.0, (320, 240))
    for k in range(64):
        img = np.full((240, 320, 3), 40, np.uint8)
        cv2.circle(img, (int(160 + 60 * np.sin(k / 5)), 120), 30, (90, 200, 250), -1, cv2.LINE_AA)
        writer.write(img)
    writer.release()
    info = json.loads(subprocess.run([oscilens, "video", "info", path, "--json"], check=True,
                                     capture_output=True, text=True).stdout)
    out = os.path.join(tmp, name)
    subprocess.run([oscilens, "video", "export", path, "--out", out], check=True, capture_output=True)
    cap = cv2.VideoCapture(path)
    diffs = []
    for k in range(info["frames"]):
        ok, bgr = cap.read()
        theirs = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY).astype(float)
        ours = cv2.imread(os.path.join(out, f"frame_{k:06d}.png"), cv2.IMREAD_UNCHANGED).astype(float)
        diffs.append(ours - theirs)
    d = np.array(diffs)
    worst = max(worst, np.abs(d).max())
    print(f"{name}: {info['frames']} frames at {info['fps']} fps; vs OpenCV {cv2.__version__}: "
          f"max |Δ| {np.abs(d).max():.0f}, RMS {np.sqrt((d ** 2).mean()):.3f} grey levels")
# JPEG decoders differ by a few levels in their IDCT and colour conversion.
sys.exit(0 if worst <= 5 else 1)
