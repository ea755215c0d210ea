"""Corner accuracy against the truth on rendered boards (`oscilens synth boards`):
OpenCV's findChessboardCornersSB (with and without CALIB_CB_ACCURACY) and
findChessboardCorners + cornerSubPix, and Oscilens' corners from a camera file of
`oscilens calibrate` on the same images.

    oscilens synth boards --out b
    oscilens calibrate --board chessboard:9x6 --square-mm 25 b/view_*.png --out b/cam.json
    python3 scripts/chessboard_truth.py b/truth.json b/cam.json

Needs opencv-python-headless and numpy.
"""
import json
import os
import sys

import cv2
import numpy as np

cv2.setNumThreads(1)


def rms_to_truth(found, truth):
    d = np.linalg.norm(found[:, None, :] - truth[None, :, :], axis=2).min(axis=1)
    return d


def main():
    truth = json.load(open(sys.argv[1]))
    cam = json.load(open(sys.argv[2]))
    folder = os.path.dirname(sys.argv[1])
    size = (truth["cols"], truth["rows"])
    ours = {os.path.basename(v["image"]): np.array(v["corners_px"]) for v in cam["views"]}
    errors = {"Oscilens": [], "OpenCV SB": [], "OpenCV SB ACCURACY": [], "OpenCV classic+cornerSubPix": []}
    found = {k: 0 for k in errors}
    for view in truth["views"]:
        t = np.array(view["corners_px"])
        img = cv2.imread(os.path.join(folder, view["image"]), cv2.IMREAD_GRAYSCALE)
        results = {}
        if len(ours.get(view["image"], [])):
            results["Oscilens"] = ours[view["image"]]
        ok, c = cv2.findChessboardCornersSB(img, size)
        if ok:
            results["OpenCV SB"] = c.reshape(-1, 2)
        ok, c = cv2.findChessboardCornersSB(img, size, flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
        if ok:
            results["OpenCV SB ACCURACY"] = c.reshape(-1, 2)
        ok, c = cv2.findChessboardCorners(img, size)
        if ok:
            c = cv2.cornerSubPix(img, c, (11, 11), (-1, -1),
                                 (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01))
            results["OpenCV classic+cornerSubPix"] = c.reshape(-1, 2)
        for name, corners in results.items():
            found[name] += 1
            errors[name].extend(rms_to_truth(corners.astype(np.float64), t))
    for name, e in errors.items():
        e = np.array(e)
        if len(e):
            print(f"{name:30s}: {found[name]} of {len(truth['views'])} boards, corner RMS error {np.sqrt(np.mean(e ** 2)):.4f} px, worst {e.max():.4f} px")
        else:
            print(f"{name:30s}: no board found")


if __name__ == "__main__":
    main()
