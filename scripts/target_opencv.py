#!/usr/bin/env python3
"""The peer of `oscilens track target` on a side-by-side stereo AVI: OpenCV decodes
each frame, splits it at half its width, and follows one marker per view by
normalised cross-correlation (matchTemplate, TM_CCOEFF_NORMED) of the first frame's
template within +-8 px of the last position, refined by a parabola through the NCC
peak and its neighbours on each axis — the usual sub-pixel template tracker.

    scripts/target_opencv.py stereo.avi LU LV RU RV [--template 33] [--truth truth.csv
                             --stereo stereo.json] [--out tracks.csv]

With --truth and --stereo: the RMS error of each view's pixels against the true
marker's projection (the stereo file's cameras, OpenCV's projectPoints).
"""
import argparse
import json
import sys

import cv2
import numpy as np


def parabola(m, y, x):
    def off(a, b, c):
        d = a - 2 * b + c
        return 0.0 if d >= 0 else 0.5 * (a - c) / d
    dx = off(m[y, x - 1], m[y, x], m[y, x + 1]) if 0 < x < m.shape[1] - 1 else 0.0
    dy = off(m[y - 1, x], m[y, x], m[y + 1, x]) if 0 < y < m.shape[0] - 1 else 0.0
    return dx, dy


def main():
    p = argparse.ArgumentParser()
    p.add_argument("avi")
    p.add_argument("at", nargs=4, type=float)
    p.add_argument("--template", type=int, default=33)
    p.add_argument("--search", type=int, default=8)
    p.add_argument("--truth")
    p.add_argument("--stereo")
    p.add_argument("--out")
    p.add_argument("--compare", help="an Oscilens tracks2d.csv to score against the same truth")
    a = p.parse_args()
    cap = cv2.VideoCapture(a.avi)
    ok, frame = cap.read()
    if not ok:
        sys.exit(f"{a.avi}: no frames")
    half = frame.shape[1] // 2
    starts = [(a.at[0], a.at[1]), (a.at[2], a.at[3])]
    t2 = a.template // 2
    templates, last, tracks = [], [], [[], []]
    grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY).astype(np.float32)
    for k, (u, v) in enumerate(starts):
        view = grey[:, k * half:(k + 1) * half]
        cu, cv_ = int(round(u)), int(round(v))
        templates.append(view[cv_ - t2:cv_ + t2 + 1, cu - t2:cu + t2 + 1].copy())
        last.append((u, v))
        tracks[k].append((u, v))
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        grey = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY).astype(np.float32)
        for k in range(2):
            view = grey[:, k * half:(k + 1) * half]
            u, v = last[k]
            cu, cv_ = int(round(u)), int(round(v))
            r = t2 + a.search
            window = view[cv_ - r:cv_ + r + 1, cu - r:cu + r + 1]
            m = cv2.matchTemplate(window, templates[k], cv2.TM_CCOEFF_NORMED)
            _, _, _, (x, y) = cv2.minMaxLoc(m)
            dx, dy = parabola(m, y, x)
            # Offsets relative to the first frame's template centre.
            nu = cu + (x - a.search) + dx + (starts[k][0] - round(starts[k][0]))
            nv = cv_ + (y - a.search) + dy + (starts[k][1] - round(starts[k][1]))
            last[k] = (nu, nv)
            tracks[k].append((nu, nv))
    if a.out:
        with open(a.out, "w") as f:
            f.write("frame,camera,u_px,v_px\n")
            for k, name in enumerate(["left", "right"]):
                for i, (u, v) in enumerate(tracks[k]):
                    f.write(f"{i},{name},{u:.6f},{v:.6f}\n")
    print(f"{len(tracks[0])} frames per view")
    if a.truth and a.stereo:
        st = json.load(open(a.stereo))
        truth = np.loadtxt(a.truth, delimiter=",", skiprows=1, usecols=(3, 4, 5), ndmin=2)
        r = np.array(st["R"], dtype=np.float64)
        t = np.array(st["T"], dtype=np.float64)
        for k, (name, rvec, tvec) in enumerate(
            [("left", np.zeros(3), np.zeros(3)), ("right", cv2.Rodrigues(r)[0].ravel(), t)]
        ):
            c = st[name]
            km = np.array([[c["fx"], c.get("skew", 0.0), c["cx"]], [0, c["fy"], c["cy"]], [0, 0, 1]])
            px, _ = cv2.projectPoints(truth, rvec, tvec, km, np.array(c["dist"], dtype=np.float64))
            runs = [("OpenCV", np.array(tracks[k]))]
            if a.compare:
                rows = [l.split(",") for l in open(a.compare).read().splitlines()[1:]]
                runs.append(("Oscilens", np.array([[float(r[4]), float(r[5])] for r in rows if r[2] == name])))
            for label, est in runs:
                n = min(len(est), len(px))
                err = est[:n] - px[:n, 0, :]
                err -= err.mean(axis=0)
                rms = np.sqrt((err ** 2).sum(axis=1).mean())
                print(f"{name} ({label}): RMS error about the mean {rms:.4f} px")


if __name__ == "__main__":
    main()
