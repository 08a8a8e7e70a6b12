"""References for lemo-scene's PROX pieces.

usage: prox_ref.py DIR
* projection: reads DIR/cam_pts.npy [N,3] and DIR/intr.json {fx,fy,cx,cy}; writes DIR/uv.npy [N,2] and
  DIR/uv_grad.npy = d(sum(uv * DIR/uv_w.npy))/d(points) with u = fx*X/Z + cx, v = fy*Y/Z + cy.
* cam2world: reads DIR/c2w.json (4x4) and applies it to cam_pts: DIR/world.npy.
* smplx vertex joints: DIR/extra_ids.json = the vertex ids the installed `smplx` package's
  VertexJointSelector appends after the 55 skeleton joints (SMPL-X, hands and feet on), in order.
* a PROX-style pickle DIR/proxd/results/s001_frame_00001__00.00.00.033/000.pkl (float32 [1,n] arrays).
"""
import json
import os
import pickle
import sys

import numpy as np
import torch

d = sys.argv[1]
p = torch.from_numpy(np.load(f"{d}/cam_pts.npy")).requires_grad_(True)
k = json.load(open(f"{d}/intr.json"))
uv = torch.stack([k["fx"] * p[:, 0] / p[:, 2] + k["cx"], k["fy"] * p[:, 1] / p[:, 2] + k["cy"]], dim=1)
(uv * torch.from_numpy(np.load(f"{d}/uv_w.npy"))).sum().backward()
np.save(f"{d}/uv.npy", uv.detach().numpy())
np.save(f"{d}/uv_grad.npy", p.grad.numpy())

m = np.array(json.load(open(f"{d}/c2w.json")))
x = np.load(f"{d}/cam_pts.npy")
np.save(f"{d}/world.npy", x @ m[:3, :3].T + m[:3, 3])

from smplx.vertex_ids import vertex_ids
from smplx.vertex_joint_selector import VertexJointSelector

sel = VertexJointSelector(vertex_ids=vertex_ids["smplx"], use_hands=True, use_feet_keypoints=True)
json.dump([int(i) for i in sel.extra_joints_idxs.tolist()], open(f"{d}/extra_ids.json", "w"))

rng = np.random.default_rng(0)
fit = {
    "transl": rng.normal(size=(1, 3)).astype(np.float32),
    "global_orient": rng.normal(size=(1, 3)).astype(np.float32),
    "betas": rng.normal(size=(1, 10)).astype(np.float32),
    "body_pose": rng.normal(size=(1, 63)).astype(np.float32),
    "pose_embedding": rng.normal(size=(1, 32)).astype(np.float32),
    "left_hand_pose": rng.normal(size=(1, 12)).astype(np.float32),
    "right_hand_pose": rng.normal(size=(1, 12)).astype(np.float32),
    "jaw_pose": rng.normal(size=(1, 3)).astype(np.float32),
    "leye_pose": np.zeros((1, 3), np.float32),
    "reye_pose": np.zeros((1, 3), np.float32),
    "expression": rng.normal(size=(1, 10)).astype(np.float32),
    "camera_rotation": np.eye(3, dtype=np.float32)[None],
    "camera_translation": np.zeros((1, 3), np.float32),
    "gender": "male",
}
out = f"{d}/proxd/results/s001_frame_00001__00.00.00.033"
os.makedirs(out, exist_ok=True)
with open(f"{out}/000.pkl", "wb") as f:
    pickle.dump(fit, f, protocol=2)
np.savez(f"{d}/fit_expected.npz", **{k: v.astype(np.float64) for k, v in fit.items() if k != "gender"})
