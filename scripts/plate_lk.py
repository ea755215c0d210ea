"""The natural-texture speed case beside OpenCV: 200 frames of the DIC Challenge's
open-hole plate (oht_cfrp_0.bmp) moved by a seeded sub-pixel vibration (a 0.4 px
sine in v and 0.15 px in u, written as 8-bit PNGs by cubic interpolation), 960 points on
a 24 x 40 grid, and OpenCV's calcOpticalFlowPyrLK from frame 0 to every frame with a
forward-backward check (the same window and levels as the Oscilens run).

    python3 scripts/plate_lk.py make ../shared/data/opencorr_2d_dic /tmp/plate200
    python3 scripts/plate_lk.py track /tmp/plate200 [WINDOW] [LEVELS]
    python3 scripts/plate_lk.py compare /tmp/plate200 points.csv

`make` also writes points.csv (point,u_px,v_px) and truth.csv (frame,du_px,dv_px).
"""
import glob
import sys

import cv2
import numpy as np

FRAMES = 200


def make(data, out):
    import os
    os.makedirs(out, exist_ok=True)
    ref = cv2.imread(f"{data}/oht_cfrp_0.bmp", cv2.IMREAD_GRAYSCALE).astype(np.float32)
    t = np.arange(FRAMES) / 1000.0
    du, dv = 0.15 * np.sin(2 * np.pi * 37 * t + 0.3), 0.4 * np.sin(2 * np.pi * 37 * t)
    with open(f"{out}/truth.csv", "w") as f:
        f.write("frame,du_px,dv_px\n")
        for k in range(FRAMES):
            # Frame k shows the reference moved by (du, dv): it samples the reference at x - d.
            m = np.float32([[1, 0, du[k]], [0, 1, dv[k]]])
            img = cv2.warpAffine(ref, m, (ref.shape[1], ref.shape[0]), flags=cv2.INTER_CUBIC,
                                 borderMode=cv2.BORDER_REFLECT)
            cv2.imwrite(f"{out}/frame_{k:04d}.png", np.clip(np.round(img), 0, 255).astype(np.uint8))
            f.write(f"{k},{du[k]:.9f},{dv[k]:.9f}\n")
    with open(f"{out}/points.csv", "w") as f:
        f.write("point,u_px,v_px\n")
        k = 0
        for j in range(40):
            for i in range(24):
                f.write(f"{k},{40 + 8 * i},{60 + 20 * j}\n")
                k += 1


def track(folder, window=21, levels=3):
    files = sorted(glob.glob(f"{folder}/frame_*.png"))
    pts = np.loadtxt(f"{folder}/points.csv", delimiter=",", skiprows=1)[:, 1:].astype(np.float32)
    p0 = pts.reshape(-1, 1, 2)
    first = cv2.imread(files[0], cv2.IMREAD_GRAYSCALE)
    kept = 0
    for name in files:
        img = cv2.imread(name, cv2.IMREAD_GRAYSCALE)
        win = (window, window)
        p1, st, _ = cv2.calcOpticalFlowPyrLK(first, img, p0, None, winSize=win, maxLevel=levels - 1)
        back, st2, _ = cv2.calcOpticalFlowPyrLK(img, first, p1, None, winSize=win, maxLevel=levels - 1)
        ok = (st[:, 0] == 1) & (st2[:, 0] == 1) & (np.linalg.norm((back - p0)[:, 0], axis=1) < 0.1)
        kept += int(ok.sum())
    print(f"OpenCV {cv2.__version__} LK + forward-backward: {kept} of {len(files) * len(pts)} kept")


def compare(folder, points_csv):
    truth = np.loadtxt(f"{folder}/truth.csv", delimiter=",", skiprows=1)
    pts = np.loadtxt(f"{folder}/points.csv", delimiter=",", skiprows=1)
    err, lost = [], 0
    for line in open(points_csv).read().splitlines()[1:]:
        f = line.split(",")
        if f[8] != "ok":
            lost += 1
            continue
        k, p = int(f[0]), int(f[2])
        # Frame 0 is the reference: its own shift is the origin.
        d = truth[k, 1:] - truth[0, 1:]
        err.append((float(f[3]) - pts[p, 1] - d[0], float(f[4]) - pts[p, 2] - d[1]))
    e = np.array(err)
    print(f"{len(e)} kept, {lost} lost; RMS error u {np.sqrt((e[:, 0] ** 2).mean()):.4f} px, "
          f"v {np.sqrt((e[:, 1] ** 2).mean()):.4f} px")


if __name__ == "__main__":
    what = sys.argv[1]
    if what == "make":
        make(sys.argv[2], sys.argv[3])
    elif what == "track":
        track(sys.argv[2], *(int(a) for a in sys.argv[3:5]))
    else:
        compare(sys.argv[2], sys.argv[3])
