"""Independent numpy reference for every metric of lemo-metrics.

Usage: metrics_ref.py OUT_DIR
Writes OUT_DIR/cases.npz with random inputs (fixed seed) and the expected values, computed here
straight from the formulas in docs/metrics.md (vectorised numpy, np.fft, np.linalg.svd), not from
the Rust code's algorithm. The Rust test `reference.rs` reads the inputs, recomputes, and compares.
"""
import sys
import os
import numpy as np

rng = np.random.default_rng(20211011)
out = {}
FPS = 30.0
from pskl_ref import EPS, mean_power_spectrum, normalise, pskl  # noqa: E402  (beside this script)


T_PS, M_PS = 40, 7
# Smooth-ish random walks plus noise, different statistics per dataset.
a = np.cumsum(rng.normal(size=(5, T_PS, M_PS, 3)) * 0.01, axis=1)
b = np.cumsum(np.cumsum(rng.normal(size=(3, T_PS, M_PS, 3)) * 0.002, axis=1), axis=1) + rng.normal(size=(3, T_PS, M_PS, 3)) * 0.003
b[:, :, 2, 1] = 0.5           # one static feature in b: zero acceleration, the epsilon matters
out["pskl_a"] = a
out["pskl_b"] = b
ab, ba = pskl(a, b, FPS)
out["pskl_ab"] = np.array(ab)
out["pskl_ba"] = np.array(ba)
out["pskl_ps_a"] = mean_power_spectrum(a, FPS)            # [E, F]
out["pskl_ps_b_norm"] = normalise(mean_power_spectrum(b, FPS))
# odd number of features (M = 5 -> F = 15) with one sequence given as [T, M, 3]
c = rng.normal(size=(T_PS + 3, 5, 3)) * 0.02
d = rng.normal(size=(2, T_PS + 3, 5, 3)) * 0.02
out["pskl_c"] = c
out["pskl_d"] = d
cd, dc = pskl(c[None], d, 25.0)
out["pskl_cd"] = np.array([cd, dc])

# ---------------------------------------------------------------- non-collision
T_NC, V_NC = 30, 60
sdf = rng.normal(size=(T_NC, V_NC)) * 0.05 + 0.11
sdf[:8] = np.abs(sdf[:8]) + 0.001       # some clean frames
sdf[8, :] = -0.01                        # a frame fully inside
sdf[9, :5] = 0.0                         # zeros count as outside
sdf[9, 5:] = 0.2
sdf[9, 0] = -1e-6
out["nc_sdf"] = sdf
frame = np.where((sdf < 0).any(axis=1), (sdf >= 0).mean(axis=1), 1.0)
out["nc_per_frame"] = frame
out["nc_score"] = np.array(frame.mean())
out["nc_pen_ratio"] = np.array((sdf < 0).any(axis=1).mean())

# ---------------------------------------------------------------- 2DJE
SMPLX_TO_BODY25 = [55, 12, 17, 19, 21, 16, 18, 20, 0, 2, 5, 8, 1, 4, 7, 56, 57, 58, 59, 60, 61, 62, 63, 64, 65]
T_2D = 12
smplx2d = rng.uniform(0, 1920, size=(T_2D, 127, 2))
proj = smplx2d[:, SMPLX_TO_BODY25]
kp = proj + rng.normal(size=proj.shape) * 15.0
conf = rng.uniform(0, 1, size=(T_2D, 25))
conf[conf < 0.2] = 0.0
THR = 0.3
valid = conf > THR
valid[:, [1, 9, 12]] = False
d2 = np.linalg.norm(proj - kp, axis=-1)
out["j2d_smplx"] = smplx2d
out["j2d_kp"] = kp
out["j2d_conf"] = conf
out["j2d_thr"] = np.array(THR)
out["j2d_mean"] = np.array(d2[valid].mean())
out["j2d_valid"] = np.array(valid.sum())
with np.errstate(invalid="ignore"):
    out["j2d_per_joint"] = np.where(valid.sum(0) > 0, (d2 * valid).sum(0) / np.maximum(valid.sum(0), 1), np.nan)

# ---------------------------------------------------------------- 3D errors
T_3D, J_3D = 25, 22
gt = rng.normal(size=(T_3D, J_3D, 3)) * 0.4 + np.array([0.0, 0.0, 1.0])
pred = gt + rng.normal(size=gt.shape) * 0.03
# a frame of pred that is a rotated, scaled, shifted copy of gt (PA error ~ 0)
th = 0.7
rz = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1.0]])
pred[3] = 1.3 * gt[3] @ rz.T + np.array([0.2, -0.1, 0.5])
# a mirrored frame (the best proper rotation must not be a reflection)
pred[4] = gt[4] * np.array([-1.0, 1.0, 1.0])
out["p3_gt"] = gt
out["p3_pred"] = pred
err = np.linalg.norm(pred - gt, axis=-1)
out["mpjpe"] = np.array(err.mean())
out["mpjpe_per_point"] = err.mean(0)
out["mpjpe_per_frame"] = err.mean(1)


def procrustes_aligned(s1, s2):
    # similarity Procrustes (Umeyama) of s1 [K,3] onto s2 by SVD, reflection excluded
    mu1, mu2 = s1.mean(0), s2.mean(0)
    x1, x2 = s1 - mu1, s2 - mu2
    var1 = (x1 ** 2).sum()
    k = x1.T @ x2
    u, s, vh = np.linalg.svd(k)
    v = vh.T
    z = np.eye(3)
    z[-1, -1] = np.sign(np.linalg.det(u @ v.T))
    r = v @ z @ u.T
    scale = np.trace(r @ k) / var1
    t = mu2 - scale * (r @ mu1)
    return scale * s1 @ r.T + t


pa = np.stack([procrustes_aligned(pred[f], gt[f]) for f in range(T_3D)])
pa_err = np.linalg.norm(pa - gt, axis=-1)
out["pa_mpjpe"] = np.array(pa_err.mean())
out["pa_per_point"] = pa_err.mean(0)
mask = rng.uniform(size=(T_3D, J_3D)) > 0.3
out["split_mask"] = mask.astype(np.int64)
out["split"] = np.array([err.mean(), err[mask].mean(), err[~mask].mean(), mask.sum(), (~mask).sum()])
mask_j = rng.uniform(size=J_3D) > 0.5
out["split_mask_j"] = mask_j.astype(np.int64)
mj = np.broadcast_to(mask_j, err.shape)
out["split_j"] = np.array([err[mj].mean(), err[~mj].mean()])

# ---------------------------------------------------------------- dynamics
acc = lambda x: (x[2:] - 2 * x[1:-1] + x[:-2]) * FPS ** 2
acc_n = np.linalg.norm(acc(pred), axis=-1)
out["acc_mean"] = np.array(acc_n.mean())
out["acc_per_frame"] = acc_n.mean(1)
acc_e = np.linalg.norm(acc(pred) - acc(gt), axis=-1)
out["acc_err"] = np.array(acc_e.mean())
out["acc_err_per_frame"] = acc_e.mean(1)
jerk = (pred[3:] - 3 * pred[2:-1] + 3 * pred[1:-2] - pred[:-3]) * FPS ** 3
out["jitter"] = np.array(np.linalg.norm(jerk, axis=-1).mean())

# ---------------------------------------------------------------- skating, ground, contact
T_SK = 60
feet = np.zeros((T_SK, 24, 3))
feet[:] = rng.normal(size=(T_SK, 24, 3)) * 0.3 + np.array([0, 0, 0.9])
for j in (7, 10, 8, 11):
    feet[:, j, 2] = rng.uniform(-0.02, 0.2, size=T_SK)
    steps = rng.normal(size=(T_SK, 2)) * 0.006 * (rng.uniform(size=(T_SK, 1)) > 0.4)
    feet[:, j, :2] = np.cumsum(steps, axis=0)
out["sk_joints"] = feet


def skating(j, up, floor, ank_h, toe_h, speed, fps):
    hor = [a for a in range(3) if a != up]
    res = {}
    for side, (ank, toe) in (("l", (7, 10)), ("r", (8, 11))):
        ok = np.ones(j.shape[0] - 1, dtype=bool)
        for jj, h in ((ank, ank_h), (toe, toe_h)):
            height = j[:-1, jj, up] - floor
            v = np.linalg.norm(j[1:, jj][:, hor] - j[:-1, jj][:, hor], axis=-1) * fps
            ok &= (height < h) & (v > speed)
        res[side] = ok
    return np.array([(res["l"] | res["r"]).mean(), res["l"].mean(), res["r"].mean(), (res["l"] & res["r"]).mean()])


out["sk_z"] = skating(feet, 2, 0.0, 0.10, 0.10, 0.10, FPS)
feet_y = feet[..., [0, 2, 1]] + np.array([0.0, 0.05, 0.0])       # y up, floor at 0.05
out["sk_joints_y"] = feet_y
out["sk_y"] = skating(feet_y, 1, 0.05, 0.15, 0.10, 0.10, FPS)


def skating_rohm(j, floor, fps):
    """RoHM's evaluation rule, restated: per step, a foot skates when its ankle (below 0.10 + 0.05 m)
    and its toe (below 0.10 m) are low and both move faster than 0.10 m/s horizontally; the step
    counts when both feet skate."""
    low = {7: 0.15, 10: 0.10, 8: 0.15, 11: 0.10}
    moving = {k: np.linalg.norm(j[1:, k, :2] - j[:-1, k, :2], axis=-1) * fps > 0.10 for k in low}
    near = {k: (j[:-1, k, 2] - floor) < h for k, h in low.items()}
    foot = lambda a, t: moving[a] & moving[t] & near[a] & near[t]
    return np.array([(foot(7, 10) & foot(8, 11)).mean()])


out["sk_rohm"] = skating_rohm(feet, 0.0, FPS)

low = feet[..., 2].min(axis=1)
depth = np.maximum(0.0, 0.0 - low)
TOL = 0.005
pen = depth > TOL
out["gp"] = np.array([pen.mean(), depth[pen].mean() if pen.any() else 0.0, depth.mean(), depth.max()])
out["gp_tol"] = np.array(TOL)

cp = rng.uniform(size=(T_SK, 4)) > 0.5
cg = rng.uniform(size=(T_SK, 4)) > 0.6
tp = (cp & cg).sum(); fp = (cp & ~cg).sum(); fn = (~cp & cg).sum()
prec = tp / (tp + fp); rec = tp / (tp + fn)
out["ct_pred"] = cp.astype(np.int64)
out["ct_gt"] = cg.astype(np.int64)
out["ct"] = np.array([prec, rec, 2 * prec * rec / (prec + rec), (cp == cg).mean()])

# contact labels from motion: height < 0.1 and 3D speed < 0.2 m/s (step t->t+1, last reuses previous)
jj = [7, 10, 8, 11]
p = feet[:, jj]
sp = np.linalg.norm(p[1:] - p[:-1], axis=-1) * FPS
sp = np.concatenate([sp, sp[-1:]], axis=0)
out["cl"] = ((p[..., 2] < 0.1) & (sp < 0.2)).astype(np.int64)

os.makedirs(sys.argv[1], exist_ok=True)
np.savez(os.path.join(sys.argv[1], "cases.npz"), **out)
print("wrote", len(out), "arrays")
