#!/usr/bin/env python3
"""OpenCV's calibration of real photos of a circle grid or a ChArUco board: the peer of
`oscilens calibrate --board ...` on the same files (the real-photo tests in
tests/cli/calibrate.rs quote the RMS this prints).

    scripts/photos_opencv.py --board circles:10x8 --square-mm 25 IMAGE...
    scripts/photos_opencv.py --board acircles:4x11 --square-mm 20 IMAGE...
    scripts/photos_opencv.py --board charuco:4x4:DICT_5X5_100:legacy \
        --square-mm 45 --marker-mm 30 [--model k1k2] IMAGE...

Circle grids: findCirclesGrid with its default blob detector and, where that finds no
grid, again with CALIB_CB_CLUSTERING (what OpenCV's users do when a photo has
clutter beside the grid). ChArUco: CharucoDetector. Then
calibrateCamera (5 coefficients, or k1 k2 with CALIB_FIX_K3 | CALIB_ZERO_TANGENT_DIST
under --model k1k2). Prints per view the points read, then the RMS, fx, fy, cx, cy, the
distortion and the time of detection and calibration (one core).

Needs opencv-python-headless (with aruco) and numpy.
"""
import argparse
import sys
import time

import cv2
import numpy as np

cv2.setNumThreads(1)


def circle_grid(kind, cols, rows, pitch):
    """The grid's points in mm in OpenCV's order (row by row), its flags and detector."""
    if kind == "acircles":
        pts = [((2 * c + r % 2) * pitch, r * pitch, 0.0) for r in range(rows) for c in range(cols)]
        flags = cv2.CALIB_CB_ASYMMETRIC_GRID
    else:
        pts = [(c * pitch, r * pitch, 0.0) for r in range(rows) for c in range(cols)]
        flags = cv2.CALIB_CB_SYMMETRIC_GRID
    return np.array(pts, np.float32), flags


def read_circles(gray, size, flags):
    ok, centres = cv2.findCirclesGrid(gray, size, flags=flags)
    if not ok:
        ok, centres = cv2.findCirclesGrid(gray, size, flags=flags | cv2.CALIB_CB_CLUSTERING)
    return centres if ok else None


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--board", required=True)
    p.add_argument("--square-mm", type=float, required=True)
    p.add_argument("--marker-mm", type=float)
    p.add_argument("--model", choices=["full", "k1k2"], default="full")
    p.add_argument("images", nargs="+")
    a = p.parse_args()
    kind, _, rest = a.board.partition(":")
    dims, _, extra = rest.partition(":")
    cols, rows = (int(v) for v in dims.split("x"))

    object_points, image_points, size = [], [], None
    t_detect = 0.0
    if kind in ("circles", "acircles"):
        board, flags = circle_grid(kind, cols, rows, a.square_mm)
    elif kind == "charuco":
        dict_name, _, layout = extra.partition(":")
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dict_name))
        charuco = cv2.aruco.CharucoBoard((cols, rows), a.square_mm, a.marker_mm, dictionary)
        charuco.setLegacyPattern(layout == "legacy")
        detector = cv2.aruco.CharucoDetector(charuco)
    else:
        sys.exit(f"--board {a.board}: expected circles:, acircles: or charuco:")

    for path in a.images:
        gray = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if gray is None:
            sys.exit(f"{path}: not an image OpenCV reads")
        size = gray.shape[::-1]
        t = time.perf_counter()
        if kind == "charuco":
            corners, ids, _, _ = detector.detectBoard(gray)
            t_detect += time.perf_counter() - t
            n = 0 if ids is None else len(ids)
            if n >= 6:
                obj, img = charuco.matchImagePoints(corners, ids)
                object_points.append(obj)
                image_points.append(img)
        else:
            centres = read_circles(gray, (cols, rows), flags)
            t_detect += time.perf_counter() - t
            n = 0 if centres is None else len(centres)
            if centres is not None:
                object_points.append(board)
                image_points.append(centres)
        print(f"{path}: {n} points")

    cal_flags = 0
    if a.model == "k1k2":
        cal_flags = cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST
    t = time.perf_counter()
    rms, k, dist, _, _ = cv2.calibrateCamera(object_points, image_points, size, None, None, flags=cal_flags)
    t_cal = time.perf_counter() - t
    print(f"{len(image_points)} of {len(a.images)} views read; RMS {rms:.4f} px")
    print(f"fx {k[0, 0]:.3f}  fy {k[1, 1]:.3f}  cx {k[0, 2]:.3f}  cy {k[1, 2]:.3f} px")
    print("distortion (k1 k2 p1 p2 k3):", " ".join(f"{d:.5f}" for d in dist.ravel()[:5]))
    print(f"detection {t_detect * 1e3:.1f} ms in all, calibration {t_cal * 1e3:.1f} ms (one core)")


if __name__ == "__main__":
    main()
