"""OpenCV's ChArUco detector beside Oscilens' on the same rendered views, against their
truth: per view the markers and corners each finds, the time of
cv2.aruco.CharucoDetector.detectBoard (one core), the distance of each's corners to
the true images and of Oscilens' to OpenCV's (same corner ids), also after OpenCV's
cornerSubPix with tightened criteria (half-window 3 px, 11 px above 1000 px); then calibrateCamera
with OpenCV's corners (every view with 6 or more, partial ones too) beside Oscilens'
calibration, both against the true camera.

    oscilens synth boards --board charuco:5x7:DICT_4X4_50 --square-mm 30 --marker-mm 22 --views 12 --out DIR
    oscilens calibrate --board charuco:5x7:DICT_4X4_50 --square-mm 30 --marker-mm 22 DIR/view_*.png --out DIR/cam.json
    python3 scripts/charuco_opencv.py DIR

Oscilens' board frame puts inner corner 0 at the origin; OpenCV's puts the board's
outer corner there: the same corners one square apart. Needs opencv-python-headless
(4.7 or later) and numpy.
"""
import json
import os
import sys
import time

import cv2
import numpy as np

cv2.setNumThreads(1)


def board_of(truth):
    spec = truth["board"].split(":")
    cols, rows = (int(v) for v in spec[1].split("x"))
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, spec[2]))
    board = cv2.aruco.CharucoBoard((cols, rows), truth["square_mm"], truth["marker_mm"], dictionary)
    board.setLegacyPattern(len(spec) > 3 and spec[3] == "legacy")
    return board


def main():
    folder = sys.argv[1]
    truth = json.load(open(os.path.join(folder, "truth.json")))
    ours_path = os.path.join(folder, "cam.json")
    ours = json.load(open(ours_path)) if os.path.exists(ours_path) else None
    ours_by_image = {}
    if ours:
        # A partial view's corners are those its corner_ids name.
        for v in ours["views"]:
            px = v.get("corners_px") or []
            ids_of = v.get("corner_ids") or list(range(len(px)))
            ours_by_image[os.path.basename(v["image"])] = dict(zip(ids_of, px))
    board = board_of(truth)
    detector = cv2.aruco.CharucoDetector(board)
    objects = board.getChessboardCorners()
    times, e_cv, e_ours, apart = [], [], [], []
    e_sub, apart_sub = [], []
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-4)
    object_points, image_points = [], []
    size = None
    for view in truth["views"]:
        img = cv2.imread(os.path.join(folder, view["image"]), cv2.IMREAD_GRAYSCALE)
        size = img.shape[::-1]
        t = time.perf_counter()
        corners, ids, markers, marker_ids = detector.detectBoard(img)
        times.append(time.perf_counter() - t)
        true_px = np.array(view["corners_px"])
        n_markers = 0 if marker_ids is None else len(marker_ids)
        line = f"{view['image']}: OpenCV {n_markers} markers"
        if ids is not None and len(ids):
            ids = ids.ravel()
            c = corners.reshape(-1, 2).astype(np.float64)
            d = np.linalg.norm(c - true_px[ids], axis=1)
            e_cv.extend(d)
            line += f", {len(ids)} corners, RMS {np.sqrt(np.mean(d ** 2)):.4f} px"
            if len(ids) >= 6:
                object_points.append(objects[ids].astype(np.float32))
                image_points.append(corners.astype(np.float32))
            # OpenCV's corners refined again by cornerSubPix, its criteria tightened.
            win = 3 if max(size) <= 1000 else 11
            sub = cv2.cornerSubPix(img, corners.astype(np.float32).copy(), (win, win), (-1, -1), criteria)
            sub = sub.reshape(-1, 2).astype(np.float64)
            e_sub.extend(np.linalg.norm(sub - true_px[ids], axis=1))
            mine = ours_by_image.get(view["image"]) or {}
            for k, q, qs in zip(ids, c, sub):
                if int(k) in mine:
                    apart.append(np.linalg.norm(np.array(mine[int(k)]) - q))
                    apart_sub.append(np.linalg.norm(np.array(mine[int(k)]) - qs))
        else:
            line += ", no corners"
        mine = ours_by_image.get(view["image"]) or {}
        if mine:
            d = np.array([np.linalg.norm(np.array(q) - true_px[k]) for k, q in mine.items()])
            e_ours.extend(d)
            line += f"; Oscilens {len(mine)} corners, RMS {np.sqrt(np.mean(d ** 2)):.4f} px"
        print(line)
    print(f"OpenCV detectBoard: {1000 * np.median(times):.1f} ms per view (median)")
    for name, e in [("OpenCV", e_cv), ("OpenCV + cornerSubPix", e_sub), ("Oscilens", e_ours)]:
        if e:
            e = np.array(e)
            print(f"{name} corners against the truth: RMS {np.sqrt(np.mean(e ** 2)):.4f} px, max {e.max():.4f} px over {len(e)}")
    for name, a in [("OpenCV", apart), ("OpenCV + cornerSubPix", apart_sub)]:
        if a:
            a = np.array(a)
            print(f"Oscilens to {name} (same ids): RMS {np.sqrt(np.mean(a ** 2)):.4f} px, max {a.max():.4f} px over {len(a)}")
    cam = truth["camera"]
    print(f"truth: fx {cam['fx']:.3f} fy {cam['fy']:.3f} c ({cam['cx']:.3f}, {cam['cy']:.3f})")
    if len(image_points) >= 3:
        rms, k, _, _, _ = cv2.calibrateCamera(object_points, image_points, size, None, None)
        print(f"calibrateCamera with OpenCV's corners ({len(image_points)} views): RMS {rms:.4f} px, "
              f"fx {k[0, 0]:.3f} fy {k[1, 1]:.3f} c ({k[0, 2]:.3f}, {k[1, 2]:.3f})")
    if ours:
        print(f"Oscilens: RMS {ours['rms_px']:.4f} px, fx {ours['fx']:.3f} fy {ours['fy']:.3f} c ({ours['cx']:.3f}, {ours['cy']:.3f})")


if __name__ == "__main__":
    main()
