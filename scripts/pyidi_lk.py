"""pyIDI's LucasKanade on its synthetic speckle sequence (frames 0-9 of
data_synthetic_img), at the 12 points of its showcase notebook, ROI 25 × 25,
int_order 1: RMS error of the x (column) and y (row) displacement against
data_synthetic_generated.npy. The reference figure of core/tests/pyidi_keypoints.rs.

    python3 scripts/pyidi_lk.py ../shared/data/pyidi
"""
import sys

import cv2
import numpy as np
import pyidi

POINTS = np.array([[31, 35], [91, 35], [31, 215], [91, 215], [31, 126], [91, 126],
                   [66, 71], [35, 71], [95, 71], [66, 191], [35, 191], [95, 191]])

data = sys.argv[1] if len(sys.argv) > 1 else "../shared/data/pyidi"
frames = np.array([cv2.imread(f"{data}/data_synthetic_img_{i}.png", cv2.IMREAD_UNCHANGED) for i in range(10)])
video = pyidi.VideoReader(frames.astype(float), root="/tmp")
lk = pyidi.LucasKanade(video)
lk.set_points(POINTS)
lk.configure(roi_size=(25, 25), int_order=1, show_pbar=False, verbose=0)
disp = lk.get_displacements()
truth = np.load(f"{data}/data_synthetic_generated.npy")
dy = disp[:, :10, 0] - disp[:, :1, 0]
dx = disp[:, :10, 1] - disp[:, :1, 1]
rx = np.sqrt(np.mean((dx - truth[1, :10]) ** 2))
ry = np.sqrt(np.mean((dy - truth[2, :10]) ** 2))
print(f"pyIDI {pyidi.__version__} LucasKanade: RMS x {rx:.6f} px, y {ry:.6f} px")
