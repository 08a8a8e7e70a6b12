"""PyTorch reference for lemo-scene's losses, written from the formulas in
docs/method.md §5.2 (contact), §6.3(c) (penetration), §6.3(d) (friction), §6.4
(contact-aware foot term) and the appendix Eq. 14 (heuristic foot term).

usage: losses_ref.py DIR
inputs in DIR (float64 unless said): grid.npy [nx,ny,nz] float32, box.npy [2,3], verts.npy [T,V,3],
fric_ids.npy, part0..3.npy (int64), labels.npy [T-1,4], joints.npy [T,J,3], faces.npy [F,3] int64,
contact_ids.npy, scene_pts.npy [S,3], scene_nrm.npy [S,3], cfg.json.
outputs: <name>_val.npy (scalar) and <name>_grad.npy (gradient w.r.t. verts, or joints for `heur`).
"""
import json
import math
import sys

import numpy as np
import torch
import torch.nn.functional as F

d = sys.argv[1]
ld = lambda n: torch.from_numpy(np.load(f"{d}/{n}.npy"))
cfg = json.load(open(f"{d}/cfg.json"))
grid = ld("grid").double()[None, None]
box = ld("box")


def sdf(p):
    g = 2.0 * (p - box[0]) / (box[1] - box[0]) - 1.0
    shp = g.shape[:-1]
    g = g[..., [2, 1, 0]].reshape(1, 1, 1, -1, 3)
    return F.grid_sample(grid, g, mode="bilinear", padding_mode="border", align_corners=True).reshape(shp)


def save(name, val, x):
    x.grad = None
    val.backward()
    np.save(f"{d}/{name}_val.npy", val.detach().numpy())
    g = x.grad if x.grad is not None else torch.zeros_like(x)
    np.save(f"{d}/{name}_grad.npy", g.numpy())


zero = lambda: torch.zeros((), dtype=torch.float64)

# penetration
V = ld("verts").requires_grad_(True)
s = sdf(V)
save("pen", cfg["pen_w"] * s[s < 0].abs().sum(), V)

# friction
V = ld("verts").requires_grad_(True)
ids = ld("fric_ids")
sel = V[:, ids]
vel = sel[1:] - sel[:-1]
C = sdf(sel[:-1]) < cfg["fric_thresh"]
n = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
a = (vel * n).sum(-1)
vt = vel - a[..., None] * n
vtn = vt.norm(dim=-1)
mt = C & (vtn > cfg["fric_min_speed"])
mn = C & (a < 0)
et = cfg["fric_wt"] * (vtn[mt].mean() if mt.any() else zero())
en = cfg["fric_wn"] * (a[mn].abs().mean() if mn.any() else zero())
save("fric_t", et, V)
V = ld("verts").requires_grad_(True)
sel = V[:, ids]
vel = sel[1:] - sel[:-1]
a = (vel * n).sum(-1)
mn = C & (a < 0)
save("fric_n", cfg["fric_wn"] * (a[mn].abs().mean() if mn.any() else zero()), V)

# contact-aware foot term
V = ld("verts").requires_grad_(True)
labels = ld("labels")
tot = zero()
for k in range(4):
    part = ld(f"part{k}")
    sp = ((V[1:, part] - V[:-1, part]) * cfg["fps"]).norm(dim=-1)
    m = (labels[:, k] == 1)[:, None] & (sp > cfg["foot_thresh"])
    if m.any():
        tot = tot + sp[m].mean()
save("foot", cfg["foot_w"] * tot, V)

# heuristic foot term (Eq. 14)
Jt = ld("joints").requires_grad_(True)
J = Jt[:, cfg["heur_ids"]]
v = ((J[1:] - J[:-1]) * cfg["fps"]).norm(dim=-1)
z = J[:-1, :, 2] - cfg["heur_floor"]
m = (z <= cfg["heur_height"]) & (v >= cfg["heur_speed"])
save("heur", cfg["heur_w"] * (v[m] - cfg["heur_speed"]).sum(), Jt)

# PROX contact
V = ld("verts").requires_grad_(True)
faces = ld("faces")
cids = ld("contact_ids")
P, N = ld("scene_pts"), ld("scene_nrm")
with torch.no_grad():
    a_, b_, c_ = V[:, faces[:, 0]], V[:, faces[:, 1]], V[:, faces[:, 2]]
    fn = torch.cross(b_ - a_, c_ - a_, dim=-1)
    vn = torch.zeros_like(V)
    for k in range(3):
        vn.index_add_(1, faces[:, k], fn)
    vn = vn / vn.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    bn = vn[:, cids]
cv = V[:, cids]
T, K = cv.shape[:2]
idx = torch.cdist(cv.detach().reshape(-1, 3), P).argmin(dim=1).reshape(T, K)
r2 = ((cv - P[idx]) ** 2).sum(-1)
ang = torch.asin(torch.cross(bn, N[idx], dim=-1).norm(dim=-1).clamp(max=1.0)) * 180.0 / math.pi
valid = (ang <= cfg["contact_angle"]) & (r2.detach() < cfg["contact_maxd"] ** 2)
rob = r2 / (r2 + cfg["contact_rho"] ** 2)
save("contact", cfg["contact_w"] * (rob[valid].mean() if valid.any() else zero()), V)
