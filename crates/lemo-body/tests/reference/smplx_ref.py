"""Reference outputs of the real `smplx` package (PyPI 0.1.28) for the body-model tests.

Writes random SMPL-X-format model files (few hundred vertices, the 55 SMPL-X joints, the full key set
including hand PCA components and face landmarks) and, for a list of configurations, the vertices,
joints and gradients that `smplx.SMPLX` computes. The Rust test `smplx_reference.rs` runs this with
the set-up venv's Python and compares.

usage: smplx_ref.py OUT_DIR [--anny MODEL.npz]
"""
import json
import os
import sys

import numpy as np
import torch
import smplx
from smplx.vertex_joint_selector import VertexJointSelector

torch.set_num_threads(2)

PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 15, 20, 25, 26,
           20, 28, 29, 20, 31, 32, 20, 34, 35, 20, 37, 38, 21, 40, 41, 21, 43, 44, 21, 46, 47, 21, 49, 50, 21,
           52, 53]
VJ_NAMES = ["nose", "reye", "leye", "rear", "lear", "LBigToe", "LSmallToe", "LHeel", "RBigToe", "RSmallToe",
            "RHeel", "lthumb", "lindex", "lmiddle", "lring", "lpinky", "rthumb", "rindex", "rmiddle", "rring",
            "rpinky"]


def f32_exact(arrays):
    """smplx casts every model array to float32, even in float64 mode: store float32-exact values
    (as float64) so that a float64 comparison is meaningful."""
    return {k: (v.astype(np.float32).astype(np.float64) if v.dtype == np.float64 else v) for k, v in arrays.items()}


def random_model(rng, path, num_vertices, shape_cols):
    v, j = num_vertices, 55
    # a rough body-sized point cloud; joints regressed from nearby vertices
    v_template = rng.normal(size=(v, 3)) * np.array([0.3, 0.8, 0.15])
    j_regressor = np.zeros((j, v))
    for k in range(j):
        ids = rng.choice(v, size=6, replace=False)
        w = rng.uniform(0.1, 1.0, size=6)
        j_regressor[k, ids] = w / w.sum()
    weights = np.zeros((v, j))
    for i in range(v):
        n = rng.integers(1, 5)
        ids = rng.choice(j, size=n, replace=False)
        w = rng.uniform(0.1, 1.0, size=n)
        weights[i, ids] = w / w.sum()
    q_l, _ = np.linalg.qr(rng.normal(size=(45, 45)))
    q_r, _ = np.linalg.qr(rng.normal(size=(45, 45)))
    faces = np.stack([rng.choice(v, size=3, replace=False) for _ in range(2 * v)]).astype(np.uint32)
    arrays = dict(
        v_template=v_template,
        f=faces,
        shapedirs=rng.normal(size=(v, 3, shape_cols)) * 0.02,
        posedirs=rng.normal(size=(v, 3, 486)) * 0.01,
        J_regressor=j_regressor,
        weights=weights,
        kintree_table=np.stack([np.array([4294967295] + PARENTS[1:], dtype=np.int64), np.arange(j)]),
        hands_componentsl=q_l, hands_componentsr=q_r,
        hands_meanl=rng.normal(size=45) * 0.1, hands_meanr=rng.normal(size=45) * 0.1,
        hands_coeffsl=rng.normal(size=(5, 45)), hands_coeffsr=rng.normal(size=(5, 45)),
        lmk_faces_idx=rng.choice(len(faces), size=51).astype(np.int64),
        lmk_bary_coords=rng.dirichlet(np.ones(3), size=51),
        joint2num=np.array({"pelvis": 0}, dtype=object),
    )
    np.savez(path, **f32_exact(arrays))
    vertex_ids = {n: int(i) for n, i in zip(VJ_NAMES, rng.choice(v, size=21, replace=False))}
    with open(path[:-4] + ".vertex_ids.json", "w") as fh:
        json.dump(vertex_ids, fh)
    return vertex_ids


def run_case(model_path, vertex_ids, cfg, rng, out_path):
    dtype = torch.float64 if cfg["dtype"] == "f64" else torch.float32
    b = cfg["batch"]
    kw = dict(model_path=model_path, ext="npz", batch_size=b, dtype=dtype, flat_hand_mean=cfg["flat_hand_mean"],
              use_pca=cfg["pca"] is not None, num_pca_comps=cfg["pca"] or 6, num_expression_coeffs=cfg["num_expression"])
    if cfg["num_betas"] is not None:
        kw["num_betas"] = cfg["num_betas"]
    model = smplx.SMPLX(**kw)
    if vertex_ids is not None:
        model.vertex_joint_selector = VertexJointSelector(vertex_ids=vertex_ids)
    else:  # a model with no extra vertex joints
        model.vertex_joint_selector.extra_joints_idxs = torch.zeros(0, dtype=torch.long)
    hand = cfg["pca"] or 45
    nb = model.num_betas if cfg["betas_width"] is None else cfg["betas_width"]
    ne = model.num_expression_coeffs if cfg.get("expression_width") is None else cfg["expression_width"]

    def t(*shape, scale=1.0):
        return torch.tensor(rng.normal(size=shape) * scale, dtype=dtype, requires_grad=True)

    params = dict(
        betas=t(b, nb), expression=t(b, ne), global_orient=t(b, 3, scale=0.8),
        body_pose=t(b, 63, scale=0.4), jaw_pose=t(b, 3, scale=0.2), leye_pose=t(b, 3, scale=0.2),
        reye_pose=t(b, 3, scale=0.2), left_hand_pose=t(b, hand, scale=0.3), right_hand_pose=t(b, hand, scale=0.3),
        transl=t(b, 3))
    if cfg.get("zero_pose_row"):  # an exact zero rotation in the batch (the Rodrigues epsilon)
        with torch.no_grad():
            params["body_pose"][0].zero_()
            params["global_orient"][0].zero_()
    call = dict(params)
    if cfg["betas_width"] is not None and cfg["betas_width"] < model.num_betas:
        call["betas"] = torch.cat([params["betas"], torch.zeros(b, model.num_betas - nb, dtype=dtype)], 1)
    if ne < model.num_expression_coeffs:
        call["expression"] = torch.cat([params["expression"], torch.zeros(b, model.num_expression_coeffs - ne, dtype=dtype)], 1)
    out = model(**call)
    wv = torch.tensor(rng.normal(size=out.vertices.shape), dtype=dtype)
    wj = torch.tensor(rng.normal(size=out.joints.shape), dtype=dtype)
    loss = (out.vertices * wv).sum() + (out.joints * wj).sum()
    loss.backward()
    save = {"config": np.array(json.dumps(cfg)), "vertices": out.vertices.detach().numpy(),
            "joints": out.joints.detach().numpy(), "w_vertices": wv.numpy(), "w_joints": wj.numpy()}
    for k, p in params.items():
        save["param_" + k] = p.detach().numpy()
        save["grad_" + k] = p.grad.numpy()
    np.savez(out_path, **save)


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    rng = np.random.default_rng(20211011)
    m10 = os.path.join(out, "model_v10.npz")  # SMPL-X v1.0 layout: 20 shapedirs columns
    m11 = os.path.join(out, "model_v11.npz")  # SMPL-X v1.1 layout: 400 columns
    ids10 = random_model(rng, m10, 300, 20)
    ids11 = random_model(rng, m11, 240, 400)
    base = dict(dtype="f32", batch=3, pca=None, flat_hand_mean=True, num_betas=None, betas_width=None, num_expression=10)
    cases = [
        (m10, ids10, dict(base)),
        (m10, ids10, dict(base, pca=6, flat_hand_mean=False, batch=1)),
        (m10, ids10, dict(base, pca=12, flat_hand_mean=True, batch=5, zero_pose_row=True)),
        (m10, ids10, dict(base, flat_hand_mean=False, expression_width=4, betas_width=6)),
        (m11, ids11, dict(base, num_betas=300, num_expression=100, batch=2)),
        (m11, ids11, dict(base, num_betas=16, pca=6, batch=4)),
        (m10, ids10, dict(base, dtype="f64", pca=12, flat_hand_mean=False, zero_pose_row=True)),
        (m11, ids11, dict(base, dtype="f64", num_betas=20, batch=2)),
    ]
    if len(sys.argv) > 3 and sys.argv[2] == "--anny":
        anny = sys.argv[3]
        ids_path = anny[:-4] + ".vertex_ids.json"
        ids = json.load(open(ids_path)) if os.path.exists(ids_path) else None
        cases.append((anny, ids, dict(base, batch=2)))
        anny32 = os.path.join(out, "anny_f32exact.npz")
        np.savez(anny32, **f32_exact(dict(np.load(anny, allow_pickle=True))))
        if ids is not None:
            with open(anny32[:-4] + ".vertex_ids.json", "w") as fh:
                json.dump(ids, fh)
        cases.append((anny32, ids, dict(base, dtype="f64", batch=2)))
    index = []
    for i, (mp, ids, cfg) in enumerate(cases):
        p = os.path.join(out, f"case_{i}.npz")
        run_case(mp, ids, cfg, rng, p)
        index.append({"model": mp, "case": p, "has_vertex_ids": ids is not None})
    with open(os.path.join(out, "index.json"), "w") as fh:
        json.dump(index, fh)


if __name__ == "__main__":
    main()
