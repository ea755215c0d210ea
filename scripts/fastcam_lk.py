"""OpenCV's pyramidal Lucas–Kanade on the real FASTCAM SA-Z beam strip of pyIDI
(data_showcase.cih/.mraw: 75 frames of 640 × 40 px, 8 bit, 150 frames/s stored), at ten
points on the bars' edges with 51 × 11 px windows, each frame against frame 0 (the
previous frame's position as the start): writes core/tests/data/fastcam_lk/opencv.csv
(frame,point,u_px,v_px,status), the reference of core/tests/subset_fastcam.rs.

    python3 scripts/fastcam_lk.py ../shared/data/pyidi core/tests/data/fastcam_lk/opencv.csv
"""
import sys

import cv2
import numpy as np

# (u, v) px: the lower edge of the upper bar (v = 18) and the upper edge of the lower
# bar (v = 26), every 120 px along the strip.
POINTS = np.array([[u, v] for v in (18.0, 26.0) for u in (60.0, 180.0, 300.0, 420.0, 540.0)],
                  dtype=np.float32)

data = sys.argv[1] if len(sys.argv) > 1 else "../shared/data/pyidi"
out = sys.argv[2] if len(sys.argv) > 2 else "core/tests/data/fastcam_lk/opencv.csv"
frames = np.fromfile(f"{data}/data_showcase.mraw", dtype=np.uint8).reshape(75, 40, 640)
criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-4)
p = POINTS.reshape(-1, 1, 2).copy()
rows = []
for f in range(len(frames)):
    nxt, st, _ = cv2.calcOpticalFlowPyrLK(frames[0], frames[f], POINTS.reshape(-1, 1, 2), p.copy(),
                                          winSize=(51, 11), maxLevel=1, criteria=criteria,
                                          flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    for k in range(len(POINTS)):
        rows.append(f"{f},{k},{nxt[k, 0, 0]:.6f},{nxt[k, 0, 1]:.6f},{int(st[k, 0])}")
        if st[k, 0]:
            p[k] = nxt[k]
with open(out, "w") as fh:
    fh.write(f"# OpenCV {cv2.__version__} calcOpticalFlowPyrLK, winSize 51x11, maxLevel 1, against frame 0\n")
    fh.write("frame,point,u_px,v_px,status\n")
    fh.write("\n".join(rows) + "\n")
kept = sum(int(r.rsplit(",", 1)[1]) for r in rows)
print(f"OpenCV {cv2.__version__}: {kept} of {len(rows)} positions kept; wrote {out}")
