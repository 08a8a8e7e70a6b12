"""OpenCV's camera model in numpy (the formulas of OpenCV's calib3d documentation), as a reference
for lemo-scene's `prox::kinect`.

usage: opencv_model_ref.py DIR
reads  DIR/points.npy [N,3] (float64), DIR/pixels.npy [M,2], DIR/cam.json
       {"rvec": [3], "tvec": [3], "K": 3x3, "k": [k1,k2,p1,p2,k3]}
writes DIR/projected.npy [N,2]  = cv2.projectPoints(points, rvec, tvec, K, k)
       DIR/undistorted.npy [M,2] = cv2.undistortPoints(pixels, K, k) (5 fixed-point iterations)

With `--cv2` the same is computed with OpenCV itself (for a one-off check where it is installed).
"""
import json
import sys

import numpy as np

d = sys.argv[1]
pts = np.load(f"{d}/points.npy")
pix = np.load(f"{d}/pixels.npy")
cam = json.load(open(f"{d}/cam.json"))
rvec = np.array(cam["rvec"], dtype=np.float64)
tvec = np.array(cam["tvec"], dtype=np.float64)
K = np.array(cam["K"], dtype=np.float64)
k1, k2, p1, p2, k3 = cam["k"]
fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]

if "--cv2" in sys.argv:
    import cv2

    uv, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), rvec, tvec, K, np.array(cam["k"]))
    np.save(f"{d}/projected.npy", uv.reshape(-1, 2))
    xy = cv2.undistortPoints(pix.reshape(1, -1, 2), K, np.array(cam["k"]))
    np.save(f"{d}/undistorted.npy", xy.reshape(-1, 2))
    sys.exit(0)

# Rodrigues: R = cos(t) I + (1 - cos(t)) n n^T + sin(t) [n]_x
theta = np.linalg.norm(rvec)
if theta < 1e-300:
    R = np.eye(3)
else:
    n = rvec / theta
    nx = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    R = np.cos(theta) * np.eye(3) + (1 - np.cos(theta)) * np.outer(n, n) + np.sin(theta) * nx

P = pts @ R.T + tvec
z = P[:, 2]
inv = np.where(z != 0, 1.0 / np.where(z != 0, z, 1.0), 1.0)
x, y = P[:, 0] * inv, P[:, 1] * inv
r2 = x * x + y * y
radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
np.save(f"{d}/projected.npy", np.stack([fx * xd + cx, fy * yd + cy], axis=1))

x0 = (pix[:, 0] - cx) / fx
y0 = (pix[:, 1] - cy) / fy
x, y = x0.copy(), y0.copy()
for _ in range(5):
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    x = (x0 - dx) / radial
    y = (y0 - dy) / radial
np.save(f"{d}/undistorted.npy", np.stack([x, y], axis=1))
