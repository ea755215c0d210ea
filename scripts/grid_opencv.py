"""OpenCV-Python implementation of the papers' marker-grid tracker, for comparison with
`oscilens track grid` on the same rendered frames (`oscilens synth frames`):
warpPerspective at 4 px/mm, matchTemplate (TM_CCOEFF_NORMED) with a disc template,
local maxima, scipy's linear_sum_assignment with a gate, the 1-D parabolas, H⁻¹, and
the homography re-estimated from the matches. Prints its time per frame (one core,
decoding apart) and its 2-D RMS error against the projected true marker centres, and
the same error of an Oscilens tracks2d.csv when given.

    python3 scripts/grid_opencv.py DIR CAMERA [tracks2d.csv]

DIR is the output of `oscilens synth frames` (rig.json, truth_rig.json, truth.csv,
corners.json, CAMERA/frame_*.png). Needs opencv-python-headless, scipy, numpy.
"""
import glob
import json
import sys
import time

import cv2
import numpy as np
from scipy.ndimage import maximum_filter
from scipy.optimize import linear_sum_assignment

PX_PER_MM = 4.0
MARGIN_MM = 6.0
MIN_NCC = 0.6
GATE_MM = 1.5

cv2.setNumThreads(1)


def load(dir_, camera):
    rig = json.load(open(f"{dir_}/rig.json"))
    truth_rig = json.load(open(f"{dir_}/truth_rig.json"))
    corners = np.array(json.load(open(f"{dir_}/corners.json"))["cameras"][camera])
    cam = next(c for c in truth_rig["cameras"] if c["name"] == camera)
    k = np.array([[cam["fx"], cam["skew"], cam["cx"]], [0, cam["fy"], cam["cy"]], [0, 0, 1]])
    r = np.array(cam["pose"]["R"])
    t = np.array(cam["pose"]["t"])
    truth = np.loadtxt(f"{dir_}/truth.csv", delimiter=",", skiprows=1)
    frames = int(truth[:, 0].max()) + 1
    markers = int(truth[:, 2].max()) + 1
    xyz = truth[:, 3:6].reshape(frames, markers, 3)
    rvec, _ = cv2.Rodrigues(r)
    projected = np.stack(
        [cv2.projectPoints(np.ascontiguousarray(xyz[f]), rvec, t.astype(float), k.astype(float), np.array(cam["dist"], dtype=float))[0][:, 0, :] for f in range(frames)]
    )
    return rig, corners, projected


def track(dir_, camera, rig, corners):
    grid = rig["grid"]
    rows, cols = grid["rows"], grid["cols"]
    nominal = np.array(grid["nominal_mm"])[:, :2]
    diameter = grid.get("marker_diameter_mm") or 5.0
    lo = nominal.min(axis=0) - MARGIN_MM
    size = np.ceil((nominal.max(axis=0) + MARGIN_MM - lo) * PX_PER_MM).astype(int)
    # Rectified pixel = S·(plane − lo).
    s = np.array([[PX_PER_MM, 0, -lo[0] * PX_PER_MM], [0, PX_PER_MM, -lo[1] * PX_PER_MM], [0, 0, 1]])
    idx = [0, cols - 1, rows * cols - 1, (rows - 1) * cols]
    h, _ = cv2.findHomography(nominal[idx], corners)
    r = diameter / 2 * PX_PER_MM
    half = int(np.ceil(1.6 * r))
    # Disc template anti-aliased by 8 × 8 subsamples per pixel.
    sub = (np.arange(8) + 0.5) / 8 - 0.5
    yy, xx = np.mgrid[-half : half + 1, -half : half + 1]
    sx = xx[..., None, None] + sub[None, None, None, :]
    sy = yy[..., None, None] + sub[None, None, :, None]
    template = (sx**2 + sy**2 <= r * r).mean(axis=(2, 3)).astype(np.float32)
    nominal_rect = (nominal - lo) * PX_PER_MM
    files = sorted(glob.glob(f"{dir_}/{camera}/frame_*.png"))
    out, t_track, t_decode = [], 0.0, 0.0
    for path in files:
        t0 = time.perf_counter()
        img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        t1 = time.perf_counter()
        rect = cv2.warpPerspective(img.astype(np.float32), s @ np.linalg.inv(h), (int(size[0]), int(size[1])), flags=cv2.INTER_LINEAR)
        ncc = cv2.matchTemplate(rect, template, cv2.TM_CCOEFF_NORMED)
        peaks = (ncc == maximum_filter(ncc, size=3)) & (ncc > MIN_NCC)
        py, px = np.nonzero(peaks)
        cand = np.stack([px + half, py + half], axis=1).astype(float)
        found = np.full((len(nominal), 2), np.nan)
        if len(cand):
            d = np.linalg.norm(nominal_rect[:, None, :] - cand[None, :, :], axis=2)
            cost = np.where(d <= GATE_MM * PX_PER_MM, d, 1e6)
            ri, ci = linear_sum_assignment(cost)
            for i, c in zip(ri, ci):
                if cost[i, c] >= 1e6:
                    continue
                x, y = px[c], py[c]
                if 0 < x < ncc.shape[1] - 1 and 0 < y < ncc.shape[0] - 1:
                    l, m, rr = ncc[y, x - 1], ncc[y, x], ncc[y, x + 1]
                    u, dd = ncc[y - 1, x], ncc[y + 1, x]
                    fx = 0.5 * (l - rr) / (l - 2 * m + rr)
                    fy = 0.5 * (u - dd) / (u - 2 * m + dd)
                else:
                    fx = fy = 0.0
                found[i] = (x + half + fx, y + half + fy)
        ok = ~np.isnan(found[:, 0])
        plane = found[ok] / PX_PER_MM + lo
        pix = cv2.perspectiveTransform(plane[None, :, :], h)[0]
        frame = np.full((len(nominal), 2), np.nan)
        frame[ok] = pix
        if ok.sum() >= 4:
            h, _ = cv2.findHomography(nominal[ok], pix)
        t2 = time.perf_counter()
        out.append(frame)
        t_track += t2 - t1
        t_decode += t1 - t0
    return np.array(out), t_track / len(files), t_decode / len(files)


def rms(found, projected):
    e = found - projected[: len(found)]
    ok = ~np.isnan(e[..., 0])
    return float(np.sqrt(np.mean(np.sum(e[ok] ** 2, axis=1)))), int(ok.sum()), e.shape[0] * e.shape[1]


def main():
    dir_, camera = sys.argv[1], sys.argv[2]
    rig, corners, projected = load(dir_, camera)
    found, t_track, t_decode = track(dir_, camera, rig, corners)
    e, n, total = rms(found, projected)
    print(f"OpenCV tracker: {t_track * 1e3:.2f} ms per frame (+ {t_decode * 1e3:.2f} ms decoding), "
          f"RMS {e:.4f} px, {n} of {total} found")
    if len(sys.argv) > 3:
        rows = np.loadtxt(sys.argv[3], delimiter=",", skiprows=1, dtype=str)
        mine = np.full(projected.shape, np.nan)
        for f, _, cam, m, u, v in rows:
            if cam == camera:
                mine[int(f), int(m)] = (float(u), float(v))
        e, n, total = rms(mine, projected)
        print(f"Oscilens tracks: RMS {e:.4f} px, {n} of {total} found")


if __name__ == "__main__":
    main()
