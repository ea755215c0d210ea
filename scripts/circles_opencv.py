"""OpenCV's circle-grid detector beside Oscilens' on the same rendered views, against
their truth: per view the time of findCirclesGrid (symmetric or asymmetric grid, as
truth.json's board says; one core) and the RMS distance of OpenCV's and Oscilens'
centres to the true images of the dots' centres; then calibrateCamera with OpenCV's
centres beside Oscilens' calibration, both against the true camera.

    oscilens synth boards --board circles:9x6 --square-mm 20 --views 12 --out DIR
    oscilens calibrate --board circles:9x6 --square-mm 20 DIR/view_*.png --out DIR/cam.json
    python3 scripts/circles_opencv.py DIR

or with --board acircles:4x11 (OpenCV's asymmetric pattern) in both commands.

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
    cols, rows = truth["cols"], truth["rows"]
    asymmetric = truth.get("board", "").startswith("acircles:")
    flags = cv2.CALIB_CB_ASYMMETRIC_GRID if asymmetric else cv2.CALIB_CB_SYMMETRIC_GRID
    board = np.zeros((cols * rows, 3), np.float32)
    board[:, :2] = np.array(truth["points_mm"])
    ours_by_image = {os.path.basename(v["image"]): np.array(v["corners_px"]) for v in ours["views"]}
    opencv, times, e_cv, e_ours, apart = [], [], [], [], []
    same_order = 0
    size = None
    for view in truth["views"]:
        img = cv2.imread(os.path.join(folder, view["image"]), cv2.IMREAD_GRAYSCALE)
        size = img.shape[::-1]
        t = time.perf_counter()
        ok, centres = cv2.findCirclesGrid(img, (cols, rows), flags=flags)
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
                c = centres.reshape(-1, 2).astype(np.float64)
                apart.extend(matched(mine, c))
                same_order += int(np.linalg.norm(mine - c, axis=1).max() < 1.0)
        print(line)
    print(f"grids found: OpenCV {len(opencv)}, Oscilens {sum(1 for v in ours['views'] if v['corners_px'])} of {len(truth['views'])}")
    print(f"OpenCV findCirclesGrid: {1000 * np.median(times):.1f} ms per view (median)")
    for name, e in [("OpenCV", e_cv), ("Oscilens", e_ours)]:
        if e:
            e = np.array(e)
            print(f"{name} centres against the truth: RMS {np.sqrt(np.mean(e ** 2)):.4f} px, max {e.max():.4f} px over {len(e)}")
    if apart:
        apart = np.array(apart)
        print(f"Oscilens to OpenCV: RMS {np.sqrt(np.mean(apart ** 2)):.4f} px, max {apart.max():.4f} px; the same order in {same_order} views")
    cam = truth["camera"]
    print(f"truth: fx {cam['fx']:.3f} fy {cam['fy']:.3f} c ({cam['cx']:.3f}, {cam['cy']:.3f})")
    if len(opencv) >= 3:
        rms, k, _, _, _ = cv2.calibrateCamera([board] * len(opencv), opencv, size, None, None, flags=cv2.CALIB_FIX_K3)
        print(f"calibrateCamera with OpenCV's centres: RMS {rms:.4f} px, fx {k[0, 0]:.3f} fy {k[1, 1]:.3f} c ({k[0, 2]:.3f}, {k[1, 2]:.3f})")
    print(f"Oscilens: RMS {ours['rms_px']:.4f} px, fx {ours['fx']:.3f} fy {ours['fy']:.3f} c ({ours['cx']:.3f}, {ours['cy']:.3f})")


if __name__ == "__main__":
    main()
