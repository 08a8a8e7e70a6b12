"""PyTorch reference of lemo-fit's objective (docs/method.md §5.2, §6.3 and §6.4), written from
the spec: the real `smplx` body model, a pinhole camera, PROX's priors, the SDF penetration sum,
LEMO's friction term, E_smooth through the smoothness-prior encoder (nets_ref.py), and Stage 3's
infilling terms against given targets.

usage: objective_ref.py CASE.npz OUT.npz [--bench N]

With --bench N, the first case is instead optimised for N Adam steps (lr 0.005, after 2 warm-up
steps) and OUT.npz gets `seconds_per_iteration` and `losses`.

CASE.npz (written by tests/objective_reference.rs) holds the parameters, the inputs and a JSON
`config`; OUT.npz gets, per case `<c>`: `<c>.total`, `<c>.term.<name>` and `<c>.grad.<param>`.
"""
import json
import os
import sys

import numpy as np
import smplx
import torch
import torch.nn.functional as F
from smplx.vertex_joint_selector import VertexJointSelector

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "../../../lemo-prior/tests/reference"))
from nets_ref import AE, e_smooth, load_npz_into  # noqa: E402

torch.set_num_threads(2)

PARAMS = ["transl", "global_orient", "pose", "left_hand_pose", "right_hand_pose", "jaw_pose", "leye_pose", "reye_pose", "expression", "betas"]
BEND_INDEX = [52, 55, 9, 12]
BEND_SIGN = torch.tensor([1.0, -1.0, -1.0, -1.0])


def main(case_path, out_path, bench=0):
    c = np.load(case_path)
    cfg = json.loads(str(c["config"]))
    T = int(c["transl"].shape[0])
    vid = json.load(open(cfg["vertex_ids"]))
    model = smplx.SMPLX(model_path=cfg["model"], ext="npz", batch_size=T, flat_hand_mean=True, use_pca=False,
                        num_betas=c["betas"].shape[1], num_expression_coeffs=c["expression"].shape[1])
    model.vertex_joint_selector = VertexJointSelector(vertex_ids=vid)
    t = lambda k: torch.from_numpy(np.asarray(c[k]))
    R, tc = t("c2w_r").float(), t("c2w_t").float()
    grid = t("sdf").float()[None, None]
    box = torch.stack([t("sdf_min"), t("sdf_max")]).float()

    def sdf(p):
        g = 2.0 * (p - box[0]) / (box[1] - box[0]) - 1.0
        shp = g.shape[:-1]
        g = g[..., [2, 1, 0]].reshape(1, 1, 1, -1, 3)
        return F.grid_sample(grid, g, mode="bilinear", padding_mode="border", align_corners=True).reshape(shp)

    enc = AE(1, 64, False)
    load_npz_into(enc, [os.path.join(cfg["smooth_dir"], "Enc_last_model.safetensors"), os.path.join(cfg["smooth_dir"], "Dec_last_model.safetensors")])
    for p in enc.parameters():
        p.requires_grad_(False)
    st = np.load(cfg["smooth_stats"])
    xmean = torch.from_numpy(st["Xmean"]).float().reshape(-1)
    xstd = torch.from_numpy(np.asarray(st["Xstd"])).float().reshape(-1)

    def objective(params, w):
        o = model(betas=params["betas"], expression=params["expression"], global_orient=params["global_orient"],
                  body_pose=params["pose"], jaw_pose=params["jaw_pose"], leye_pose=params["leye_pose"],
                  reye_pose=params["reye_pose"], left_hand_pose=params["left_hand_pose"],
                  right_hand_pose=params["right_hand_pose"], transl=params["transl"])
        verts, joints = o.vertices, o.joints
        vw = verts @ R.T + tc
        jw = joints @ R.T + tc
        terms = {}
        # 2D term over the weighted slots
        slots = t("kp_slots").long()
        kp = t("keypoints").float()[:, slots]
        jm = joints[:, t("kp_joints").long()]
        proj = torch.stack([jm[..., 0] / jm[..., 2] * cfg["fx"] + cfg["cx"], jm[..., 1] / jm[..., 2] * cfg["fy"] + cfg["cy"]], -1)
        wc2 = ((torch.tensor(w["kp_weights"]).float()[None] * kp[..., 2]) ** 2)[..., None]
        r = kp[..., :2] - proj
        if w["data_term"] == "gmof":
            rho2 = w["rho"] ** 2
            terms["data_2d"] = (wc2 * (r ** 2 * rho2) / (r ** 2 + rho2)).sum() * w["data"] ** 2
        else:
            terms["data_2d"] = (wc2 * r.abs()).sum() / (T * 118 * 2) * w["data"]
        if w["pose"] > 0:
            terms["pose_prior"] = (params["pose"] ** 2).sum() * w["pose"] ** 2
        if w["shape"] > 0:
            terms["shape_prior"] = (params["betas"] ** 2).sum() * w["shape"] ** 2
        if w["hand"] > 0:
            terms["hand_prior"] = ((params["left_hand_pose"] ** 2).sum() + (params["right_hand_pose"] ** 2).sum()) * w["hand"] ** 2
        if w["expression"] > 0:
            terms["expression_prior"] = (params["expression"] ** 2).sum() * w["expression"] ** 2
        if max(w["jaw"]) > 0:
            terms["jaw_prior"] = ((params["jaw_pose"] * torch.tensor(w["jaw"]).float()) ** 2).sum()
        if w["bend"] > 0:
            terms["bend_prior"] = torch.exp(params["pose"][:, BEND_INDEX] * BEND_SIGN).sum() * w["bend"] ** 2
        if w["penetration"] > 0:
            s = sdf(vw)
            terms["penetration"] = (-s.clamp(max=0.0)).sum() * w["penetration"]
        if w.get("friction"):
            fr = w["friction"]
            sel = vw[:, t("friction_ids").long()]
            prev, vel = sel[:-1], sel[1:] - sel[:-1]
            contact = sdf(prev.detach()) < fr["threshold"]
            a = vel[..., 2]
            tan = vel[..., :2].norm(dim=-1)
            mt = contact & (tan > fr["min_speed"])
            mn = contact & (a < 0)
            terms["friction_normal"] = (a.abs() * mn).sum() / mn.sum().clamp(min=1) * fr["normal"]
            terms["friction_tangent"] = (tan * mt).sum() / mt.sum().clamp(min=1) * fr["tangent"]
        if w["smooth"] > 0:
            m81 = vw[:, t("markers81").long()]
            terms["smooth"] = e_smooth(enc, m81, jw, xmean, xstd) * w["smooth"]
        if w.get("infill_rec", 0) > 0:
            m67 = vw[:, t("markers67").long()][:-1]
            d = (t("infill_markers").float() - m67).abs()
            mask = t("infill_occluded").bool()[..., None].expand_as(d) & (d > 0)
            terms["infill_rec"] = (d * mask).sum() / mask.sum().clamp(min=1) * w["infill_rec"]
        if w.get("infill_contact"):
            fc = w["infill_contact"]
            labels = t("infill_contacts").float()
            e = torch.zeros(())
            for k in range(4):
                sel = vw[:, t(f"foot{k}").long()]
                speed = ((sel[1:] - sel[:-1]) * fc["fps"]).norm(dim=-1)
                mask = (speed > fc["threshold"]) & (labels[:, k:k + 1] > 0.5)
                e = e + (speed * mask).sum() / mask.sum().clamp(min=1)
            terms["infill_contact"] = e * fc["weight"]
        return sum(terms.values()), terms

    out = {}
    if bench:
        import time
        w = cfg["cases"][0]["weights"]
        params = {k: t(k).float().clone().requires_grad_(k != "betas") for k in PARAMS}
        opt = torch.optim.Adam([p for k, p in params.items() if k != "betas"], lr=0.005)
        losses = []
        for it in range(bench + 2):
            if it == 2:
                t0 = time.perf_counter()
            opt.zero_grad()
            total, _ = objective(params, w)
            total.backward()
            opt.step()
            losses.append(total.item())
        out["seconds_per_iteration"] = np.array((time.perf_counter() - t0) / bench)
        out["losses"] = np.array(losses)
        np.savez(out_path, **out)
        return
    for case in cfg["cases"]:
        name, w = case["name"], case["weights"]
        params = {k: t(k).float().clone().requires_grad_(True) for k in PARAMS}
        total, terms = objective(params, w)
        total.backward()
        out[f"{name}.total"] = total.detach().numpy()
        for k, v in terms.items():
            out[f"{name}.term.{k}"] = v.detach().numpy()
        for k, p in params.items():
            out[f"{name}.grad.{k}"] = p.grad.numpy()
    np.savez(out_path, **out)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[4]) if len(sys.argv) > 4 and sys.argv[3] == "--bench" else 0)
