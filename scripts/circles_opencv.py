"""OpenCV's circle-grid detector beside Oscilens' on the same rendered views, against
their truth: per view the time of findCirclesGrid (symmetric grid, one core) and the
RMS distance of OpenCV's and Oscilens' centres to the true images of the dots'
centres; then calibrateCamera with OpenCV's centres beside Oscilens' calibration,
both against the true camera.

    oscilens synth boards --board circles:9x6 --square-mm 20 --views 12 --out DIR
    oscilens calibrate --board circles:9x6 --square-mm 20 DIR/view_*.png --out DIR/cam.json
    python3 scripts/circles_opencv.py DIR

Needs opencv-python-headless and numpy.
"""
import json
import os
import sys
import time

import cv2
import numpy as np

cv2.setNumThreads(1)


def matched(found, truth):
    """Each found centre's distance to the nearest true one (the detectors' orders
    differ: OpenCV's may run along the other axis)."""
    return np.linalg.norm(found[:, None, :] - truth[None, :, :], axis=2).min(axis=1)


def main():
    folder = sys.argv[1]
    truth = json.load(open(os.path.join(folder, "truth.json")))
    ours = json.load(open(os.path.join(folder, "cam.json")))
    cols, rows, pitch = truth["cols"], truth["rows"], truth["square_mm"]
    board = np.zeros((cols * rows, 3), np.float32)
    board[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * pitch
    ours_by_image = {os.path.basename(v["image"]): np.array(v["corners_px"]) for v in ours["views"]}
    opencv, times, e_cv, e_ours, apart = [], [], [], [], []
    size = None
    for view in truth["views"]:
        img = cv2.imread(os.path.join(folder, view["image"]), cv2.IMREAD_GRAYSCALE)
        size = img.shape[::-1]
        t = time.perf_counter()
        ok, centres = cv2.findCirclesGrid(img, (cols, rows), flags=cv2.CALIB_CB_SYMMETRIC_GRID)
        times.append(time.perf_counter() - t)
        true_px = np.array(view["corners_px"])
        line = view["image"]
        if ok:
            c = centres.reshape(-1, 2).astype(np.float64)
            d = matched(c, true_px)
            e_cv.extend(d)
            opencv.append(centres.astype(np.float32))
            line += f": OpenCV RMS {np.sqrt(np.mean(d ** 2)):.4f} px"
        else:
            line += ": OpenCV found no grid"
        mine = ours_by_image.get(view["image"])
        if mine is not None and len(mine):
            d = matched(mine, true_px)
            e_ours.extend(d)
            line += f", Oscilens RMS {np.sqrt(np.mean(d ** 2)):.4f} px"
            if ok:
                apart.extend(matched(mine, centres.reshape(-1, 2).astype(np.float64)))
        print(line)
    print(f"grids found: OpenCV {len(opencv)}, Oscilens {sum(1 for v in ours['views'] if v['corners_px'])} of {len(truth['views'])}")
    print(f"OpenCV findCirclesGrid: {1000 * np.median(times):.1f} ms per view (median)")
    for name, e in [("OpenCV", e_cv), ("Oscilens", e_ours)]:
        if e:
            e = np.array(e)
            print(f"{name} centres against the truth: RMS {np.sqrt(np.mean(e ** 2)):.4f} px, max {e.max():.4f} px over {len(e)}")
    if apart:
        apart = np.array(apart)
        print(f"Oscilens to OpenCV: RMS {np.sqrt(np.mean(apart ** 2)):.4f} px, max {apart.max():.4f} px")
    cam = truth["camera"]
    print(f"truth: fx {cam['fx']:.3f} fy {cam['fy']:.3f} c ({cam['cx']:.3f}, {cam['cy']:.3f})")
    if len(opencv) >= 3:
        flags = cv2.CALIB_FIX_K3
        rms, k, _, _, _ = cv2.calibrateCamera([board] * len(opencv), opencv, size, None, None, flags=flags)
        print(f"calibrateCamera with OpenCV's centres: RMS {rms:.4f} px, fx {k[0, 0]:.3f} fy {k[1, 1]:.3f} c ({k[0, 2]:.3f}, {k[1, 2]:.3f})")
    print(f"Oscilens: RMS {ours['rms_px']:.4f} px, fx {ours['fx']:.3f} fy {ours['fy']:.3f} c ({ours['cx']:.3f}, {ours['cy']:.3f})")


if __name__ == "__main__":
    main()
