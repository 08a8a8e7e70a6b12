"""Body-model benchmark: forward + backward (vertices and joints; gradients for pose and betas) for a
batch of frames, `smplx` (PyTorch) against `lemo body bench`, same machine, same run, same thread count.

Models: the shipped Anny body, and a synthetic model of SMPL-X size (10,475 vertices, 55 joints, 486
pose blend columns, 400 shapedirs columns, skinning weights on at most 4 joints per vertex) written
to a temporary folder.

usage (through xtask): cargo xtask bench body [--batch 100] [--iters 10] [--threads 2]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import torch
import smplx

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
sys.path.insert(0, os.path.join(ROOT, "crates", "lemo-body", "tests", "reference"))
from smplx_ref import PARENTS  # noqa: E402


def synthetic_smplx_size(path, rng):
    v, j = 10475, 55
    # local skinning as in real bodies: a primary joint plus up to 3 of its tree neighbours
    neighbours = [set() for _ in range(j)]
    for k in range(1, j):
        neighbours[k].add(PARENTS[k])
        neighbours[PARENTS[k]].add(k)
    weights = np.zeros((v, j))
    for i in range(v):
        prim = rng.integers(0, j)
        near = sorted(neighbours[prim])
        n = min(len(near), rng.integers(0, 4))
        ids = [prim] + list(rng.choice(near, size=n, replace=False))
        w = rng.uniform(0.1, 1.0, size=len(ids))
        w[0] += 1.0
        weights[i, ids] = w / w.sum()
    jreg = np.zeros((j, v))
    for k in range(j):
        ids = rng.choice(v, size=20, replace=False)
        jreg[k, ids] = 1.0 / 20
    np.savez(path, v_template=rng.normal(size=(v, 3)) * 0.3, f=rng.integers(0, v, size=(20908, 3)).astype(np.uint32),
             shapedirs=rng.normal(size=(v, 3, 400)) * 0.01, posedirs=rng.normal(size=(v, 3, 486)) * 0.01,
             J_regressor=jreg, weights=weights,
             kintree_table=np.stack([np.array(PARENTS), np.arange(j)]),
             hands_componentsl=np.eye(45), hands_componentsr=np.eye(45),
             hands_meanl=np.zeros(45), hands_meanr=np.zeros(45),
             lmk_faces_idx=rng.integers(0, 20908, size=51), lmk_bary_coords=rng.dirichlet(np.ones(3), size=51))


def time_smplx(path, batch, iters, num_betas, fixed_shape):
    model = smplx.SMPLX(model_path=path, ext="npz", batch_size=batch, use_pca=False, flat_hand_mean=True,
                        num_betas=num_betas)
    g = torch.Generator().manual_seed(0)
    betas = (torch.randn(batch, num_betas, generator=g) * 0.5).requires_grad_(not fixed_shape)

    def p(n, s):
        return (torch.randn(batch, n, generator=g) * s).requires_grad_(True)

    go, bp, lh, rh, tr = p(3, 0.5), p(63, 0.3), p(45, 0.2), p(45, 0.2), p(3, 1.0)

    def step():
        out = model(betas=betas, global_orient=go, body_pose=bp, left_hand_pose=lh, right_hand_pose=rh, transl=tr)
        loss = out.vertices.square().sum() + out.joints.square().sum()
        loss.backward()
        for t in (betas, go, bp, lh, rh, tr):
            if t.grad is not None:
                t.grad.zero_()

    for _ in range(2):
        step()
    t0 = time.perf_counter()
    for _ in range(iters):
        step()
    return (time.perf_counter() - t0) * 1e3 / iters


def time_lemo(lemo, path, batch, iters, num_betas, fixed_shape, threads):
    cmd = [lemo, "body", "bench", "--model", path, "--batch", str(batch), "--iters", str(iters),
           "--num-betas", str(num_betas), "--threads", str(threads)]
    if fixed_shape:
        cmd.append("--fixed-shape")
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out)["ms_per_iter"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--lemo", required=True)
    ap.add_argument("--batch", type=int, default=100)
    ap.add_argument("--iters", type=int, default=10)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        synth = os.path.join(tmp, "smplx_size.npz")
        synthetic_smplx_size(synth, rng)
        models = [("Anny (13,718 v, no pose blend shapes)", os.path.join(ROOT, "fixtures", "anny", "anny_smplx55_tpose.npz")),
                  ("synthetic SMPL-X size (10,475 v, 486 pose blend columns)", synth)]
        print(f"batch {args.batch}, {args.iters} iterations, {args.threads} threads; ms per forward+backward")
        print("| model | betas | smplx (ms) | lemo (ms) | speed-up |")
        print("|---|---|---|---|---|")
        for name, path in models:
            for fixed in (False, True):
                t_ref = time_smplx(path, args.batch, args.iters, 10, fixed)
                t_ours = time_lemo(args.lemo, path, args.batch, args.iters, 10, fixed, args.threads)
                label = "fixed (cached shape)" if fixed else "optimised"
                print(f"| {name} | {label} | {t_ref:.1f} | {t_ours:.1f} | {t_ref / t_ours:.2f}x |", flush=True)


if __name__ == "__main__":
    main()
