"""SciPy reference for `oscilens bal`: the Ladybug BAL problem solved with
scipy.optimize.least_squares (trf, sparse Jacobian structure, x_scale='jac'), as in
SciPy's bundle-adjustment tutorial. Prints initial and final cost (½Σr²) and seconds.

    python3 scripts/bal_scipy.py ../shared/data/bal/bal-ladybug-problem-49-7776-pre-shrink-1800.txt [ftol]
"""
import sys
import time

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix


def read_bal(path):
    with open(path) as f:
        n_cams, n_pts, n_obs = map(int, f.readline().split())
        cam_idx = np.empty(n_obs, dtype=int)
        pt_idx = np.empty(n_obs, dtype=int)
        obs = np.empty((n_obs, 2))
        for i in range(n_obs):
            c, p, x, y = f.readline().split()
            cam_idx[i], pt_idx[i], obs[i] = int(c), int(p), (float(x), float(y))
        params = np.array([float(f.readline()) for _ in range(n_cams * 9 + n_pts * 3)])
    return params[: n_cams * 9].reshape(n_cams, 9), params[n_cams * 9 :].reshape(n_pts, 3), cam_idx, pt_idx, obs


def rotate(points, rot_vecs):
    theta = np.linalg.norm(rot_vecs, axis=1)[:, np.newaxis]
    with np.errstate(invalid="ignore"):
        v = np.nan_to_num(rot_vecs / theta)
    dot = np.sum(points * v, axis=1)[:, np.newaxis]
    cos, sin = np.cos(theta), np.sin(theta)
    return cos * points + sin * np.cross(v, points) + dot * (1 - cos) * v


def project(points, cams):
    p = rotate(points, cams[:, :3]) + cams[:, 3:6]
    p = -p[:, :2] / p[:, 2, np.newaxis]
    f, k1, k2 = cams[:, 6], cams[:, 7], cams[:, 8]
    n = np.sum(p**2, axis=1)
    return p * (f * (1 + k1 * n + k2 * n**2))[:, np.newaxis]


def main():
    cams, pts, ci, pi, obs = read_bal(sys.argv[1])
    ftol = float(sys.argv[2]) if len(sys.argv) > 2 else 1e-4
    nc, npt = len(cams), len(pts)

    def fun(x):
        c = x[: nc * 9].reshape(nc, 9)
        p = x[nc * 9 :].reshape(npt, 3)
        return (project(p[pi], c[ci]) - obs).ravel()

    m, n = ci.size * 2, nc * 9 + npt * 3
    a = lil_matrix((m, n), dtype=int)
    i = np.arange(ci.size)
    for s in range(9):
        a[2 * i, ci * 9 + s] = 1
        a[2 * i + 1, ci * 9 + s] = 1
    for s in range(3):
        a[2 * i, nc * 9 + pi * 3 + s] = 1
        a[2 * i + 1, nc * 9 + pi * 3 + s] = 1
    x0 = np.hstack((cams.ravel(), pts.ravel()))
    print(f"initial cost {0.5 * np.sum(fun(x0) ** 2):.6e}")
    t = time.time()
    res = least_squares(fun, x0, jac_sparsity=a, x_scale="jac", ftol=ftol, method="trf")
    print(f"final cost {res.cost:.4f} in {time.time() - t:.2f} s, {res.nfev} evaluations (ftol {ftol})")


if __name__ == "__main__":
    main()
