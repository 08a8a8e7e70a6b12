"""PyTorch reference of PROX-D's scan-to-mesh and mesh-to-scan terms (docs/method.md §5.2) on
given vertices, in float64, with brute-force nearest neighbours:

  s2m = λ_s2m · scale · Σ_{p ∈ sample} G(min_{v ∈ visible} ‖p − v‖²),
  m2s = λ_m2s · Σ_{v ∈ visible_body} G(min_{q ∈ scan} ‖v − q‖²),   G(d²) = ρ²·d²/(d² + ρ²).

usage: depth_ref.py CASE.npz OUT.npz   (OUT gets s2m, m2s, grad_s2m, grad_m2s [V, 3])
"""
import json
import sys

import numpy as np
import torch


def nearest_sq(a, b, chunk=256):
    out = []
    for i in range(0, a.shape[0], chunk):
        out.append(((a[i:i + chunk, None, :] - b[None, :, :]) ** 2).sum(-1).min(1).values)
    return torch.cat(out)


def gmof_sum(d2, rho):
    return (rho ** 2 * d2 / (d2 + rho ** 2)).sum()


def main(case_path, out_path):
    c = np.load(case_path)
    w = json.loads(str(c["weights"]))
    t = lambda k: torch.from_numpy(np.asarray(c[k]))
    out = {}
    for name in ["s2m", "m2s"]:
        v = t("vertices").double().clone().requires_grad_(True)
        if name == "s2m":
            d2 = nearest_sq(t("sample").double(), v[t("visible").long()])
            e = gmof_sum(d2, w["s2m_rho"]) * w["s2m"] * float(c["scale"])
        else:
            d2 = nearest_sq(v[t("visible_body").long()], t("scan").double())
            e = gmof_sum(d2, w["m2s_rho"]) * w["m2s"]
        e.backward()
        out[name] = e.detach().numpy()
        out[f"grad_{name}"] = v.grad.numpy()
    np.savez(out_path, **out)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
