"""OpenCV's chessboard detectors and calibrateCamera on the same images as
`oscilens calibrate`, for the comparison in issue 5: per image the time of
findChessboardCornersSB and of findChessboardCorners + cornerSubPix (one core), the
RMS distance between OpenCV-SB's corners and Oscilens' (matched by nearest corner),
and calibrateCamera's RMS and intrinsics with each set of corners.

    oscilens calibrate --board chessboard:9x6 --square-mm 25 DIR/left*.jpg --out cam.json
    python3 scripts/chessboard_opencv.py cam.json [COLS ROWS SQUARE_MM]

Needs opencv-python-headless and numpy.
"""
import json
import sys
import time

import cv2
import numpy as np

cv2.setNumThreads(1)


def main():
    cam = json.load(open(sys.argv[1]))
    cols, rows, square = (int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])) if len(sys.argv) > 4 else (9, 6, 25.0)
    board = np.zeros((cols * rows, 3), np.float32)
    board[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    sb, classic, ours, t_sb, t_classic, diffs = [], [], [], [], [], []
    size = None
    for view in cam["views"]:
        img = cv2.imread(view["image"], cv2.IMREAD_GRAYSCALE)
        size = img.shape[::-1]
        t = time.perf_counter()
        ok_sb, c_sb = cv2.findChessboardCornersSB(img, (cols, rows))
        t_sb.append(time.perf_counter() - t)
        t = time.perf_counter()
        ok_c, c_c = cv2.findChessboardCorners(img, (cols, rows))
        if ok_c:
            c_c = cv2.cornerSubPix(img, c_c, (11, 11), (-1, -1),
                                   (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01))
        t_classic.append(time.perf_counter() - t)
        mine = np.array(view["corners_px"], np.float64)
        if ok_sb:
            sb.append(c_sb.reshape(-1, 2))
        if ok_c:
            classic.append(c_c.reshape(-1, 2))
        if len(mine):
            ours.append(mine)
        if ok_sb and len(mine):
            s = c_sb.reshape(-1, 2).astype(np.float64)
            d = np.linalg.norm(mine[:, None, :] - s[None, :, :], axis=2).min(axis=1)
            diffs.extend(d)
            print(f"{view['image']}: RMS distance to OpenCV-SB {np.sqrt(np.mean(d ** 2)):.4f} px, max {d.max():.4f}")
    print(f"boards found: OpenCV-SB {len(sb)}, classic {len(classic)}, Oscilens {len(ours)} of {len(cam['views'])}")
    print(f"OpenCV time per image: SB {1000 * np.median(t_sb):.1f} ms, classic + cornerSubPix {1000 * np.median(t_classic):.1f} ms (median)")
    print(f"corner agreement Oscilens vs OpenCV-SB: RMS {np.sqrt(np.mean(np.square(diffs))):.4f} px over {len(diffs)} corners")
    for name, corners in [("OpenCV-SB", sb), ("OpenCV classic", classic)]:
        rms, k, d, _, _ = cv2.calibrateCamera([board] * len(corners), [c.astype(np.float32) for c in corners], size, None, None)
        print(f"calibrateCamera with {name} corners: RMS {rms:.4f} px, fx {k[0, 0]:.2f} fy {k[1, 1]:.2f} c ({k[0, 2]:.2f}, {k[1, 2]:.2f})")
    # Oscilens' corners are row-major in its own order; OpenCV needs board points in the same order.
    rms, k, d, _, _ = cv2.calibrateCamera([board] * len(ours), [c.astype(np.float32) for c in ours], size, None, None)
    print(f"calibrateCamera with Oscilens corners: RMS {rms:.4f} px, fx {k[0, 0]:.2f} fy {k[1, 1]:.2f} c ({k[0, 2]:.2f}, {k[1, 2]:.2f})")
    print(f"Oscilens: RMS {cam['rms_px']:.4f} px, fx {cam['fx']:.2f} fy {cam['fy']:.2f} c ({cam['cx']:.2f}, {cam['cy']:.2f})")


if __name__ == "__main__":
    main()
