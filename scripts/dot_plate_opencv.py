"""OpenCV's calibration beside Oscilens' on the dot centres Oscilens found in a stereo
set of dot-plate photos (OpenCV has no detector for these plates): per camera
cv2.calibrateCamera (its default 5-coefficient model, as Oscilens' default) on the
same points and ids, then cv2.stereoCalibrate with those intrinsics fixed; the RMS of
each beside Oscilens'. Also splits each camera's residuals into the part every view
shares per dot (the plate's own misprint, or a lens error the views do not separate)
and the scatter about it (the centres' noise).

    oscilens calibrate-stereo --board donut-dots:10x8,origin=2:2,x-marker=6,y-marker=4 \
        --square-mm 3.5 --left L*.jpeg --right R*.jpeg --out stereo.json
    python3 scripts/dot_plate_opencv.py stereo.json 10 3.5

The arguments after the file: the plate's dots per row and its pitch (mm). Needs
opencv-python-headless and numpy.
"""
import json
import sys

import cv2
import numpy as np


def main():
    stereo = json.load(open(sys.argv[1]))
    cols, pitch = int(sys.argv[2]), float(sys.argv[3])

    def board(ids):
        return np.array([[(i % cols) * pitch, (i // cols) * pitch, 0.0] for i in ids], np.float32)

    fitted = {}
    for side in ["left", "right"]:
        camera = stereo[side]
        ids = [v.get("corner_ids") or list(range(len(v["corners_px"]))) for v in camera["views"]]
        objects = [board(i) for i in ids]
        images = [np.array(v["corners_px"], np.float32).reshape(-1, 1, 2) for v in camera["views"]]
        size = (camera["width"], camera["height"])
        rms, k, d, rvecs, tvecs = cv2.calibrateCamera(objects, images, size, None, None)
        print(f"{side}: OpenCV RMS {rms:.4f} px, fx {k[0, 0]:.1f} fy {k[1, 1]:.1f} "
              f"c ({k[0, 2]:.1f}, {k[1, 2]:.1f}); Oscilens RMS {camera['rms_px']:.4f} px, "
              f"fx {camera['fx']:.1f} fy {camera['fy']:.1f} c ({camera['cx']:.1f}, {camera['cy']:.1f})")
        by_dot = {}
        for o, im, r, t, i in zip(objects, images, rvecs, tvecs, ids):
            projected, _ = cv2.projectPoints(o, r, t, k, d)
            for dot, e in zip(i, (im - projected).reshape(-1, 2)):
                by_dot.setdefault(dot, []).append(e)
        shared = np.array([np.mean(e, axis=0) for e in by_dot.values()])
        scatter = np.concatenate([np.array(e) - np.mean(e, axis=0) for e in by_dot.values()])
        print(f"  residual shared by every view, per dot: {np.sqrt((shared ** 2).sum(1).mean()):.3f} px RMS; "
              f"scatter about it {np.sqrt((scatter ** 2).sum(1).mean()):.3f} px RMS")
        fitted[side] = (ids, objects, images, k, d, size)

    # The pairs: the points both views of a pair show.
    (ids_l, _, im_l, k_l, d_l, size), (ids_r, _, im_r, k_r, d_r, _) = fitted["left"], fitted["right"]
    objects, left, right = [], [], []
    for il, pl, ir, pr in zip(ids_l, im_l, ids_r, im_r):
        common = sorted(set(il) & set(ir))
        where_l, where_r = {d: n for n, d in enumerate(il)}, {d: n for n, d in enumerate(ir)}
        objects.append(board(common))
        left.append(pl[[where_l[d] for d in common]])
        right.append(pr[[where_r[d] for d in common]])
    rms, *_rest, r, t, _e, _f = cv2.stereoCalibrate(
        objects, left, right, k_l, d_l, k_r, d_r, size, flags=cv2.CALIB_FIX_INTRINSIC)
    print(f"pair: OpenCV stereo RMS {rms:.4f} px, baseline {np.linalg.norm(t):.3f} mm; "
          f"Oscilens {stereo['rms_px']:.4f} px, {stereo['baseline_mm']:.3f} mm")


if __name__ == "__main__":
    main()
