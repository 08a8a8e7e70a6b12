"""Scene benchmark: exact SDF grid of a ~10k-triangle mesh, and penetration + friction loss forward and
backward, lemo-scene against a PyTorch implementation of the same loss on the same inputs, same
machine, same run, same thread count.

usage: bench_scene.py --bin PATH/TO/bench_scene [--dim 256] [--frames 100] [--vertices 13718]
                      [--repeats 10] [--threads 2]
(`cargo build --release -p lemo-scene --example bench_scene` builds the binary.)
lemo's loss runs its SDF sampler on --threads threads and libtorch's own ops on one thread (the
OpenMP workers would otherwise spin against the sampler); torch runs on --threads intra-op threads.
Prints one JSON object: lemo's figures, torch's loss timing and the ratio torch/lemo.
"""
import argparse
import json
import subprocess
import tempfile
import time

import numpy as np
import torch
import torch.nn.functional as F

ap = argparse.ArgumentParser()
ap.add_argument("--bin", required=True)
ap.add_argument("--dim", type=int, default=256)
ap.add_argument("--frames", type=int, default=100)
ap.add_argument("--vertices", type=int, default=13718)
ap.add_argument("--repeats", type=int, default=10)
ap.add_argument("--threads", type=int, default=2)
a = ap.parse_args()

with tempfile.TemporaryDirectory() as d:
    out = subprocess.run(
        [a.bin, "--dim", str(a.dim), "--frames", str(a.frames), "--vertices", str(a.vertices),
         "--repeats", str(a.repeats), "--threads", str(a.threads), "--dump", d],
        check=True, capture_output=True, text=True).stdout
    lemo = json.loads(out)
    grid = torch.from_numpy(np.load(f"{d}/grid.npy"))[None, None]
    box = torch.from_numpy(np.load(f"{d}/box.npy")).float()
    verts = torch.from_numpy(np.load(f"{d}/verts.npy"))
    ids = torch.from_numpy(np.load(f"{d}/ids.npy"))

torch.set_num_threads(a.threads)


def sdf(p):
    g = 2.0 * (p - box[0]) / (box[1] - box[0]) - 1.0
    shp = g.shape[:-1]
    g = g[..., [2, 1, 0]].reshape(1, 1, 1, -1, 3)
    return F.grid_sample(grid, g, mode="bilinear", padding_mode="border", align_corners=True).reshape(shp)


def loss_fn(V):
    s = sdf(V)
    pen = 0.003 * s[s < 0].abs().sum()
    sel = V[:, ids]
    vel = sel[1:] - sel[:-1]
    C = sdf(sel[:-1]).detach() < 0.01
    az = vel[..., 2]
    vt = vel[..., :2].norm(dim=-1)
    mt, mn = C & (vt > 1e-4), C & (az < 0)
    et = 20.0 * (vt[mt].mean() if mt.any() else vt.sum() * 0)
    en = 10.0 * (az[mn].abs().mean() if mn.any() else az.sum() * 0)
    return pen + et + en


times = []
value = None
for r in range(a.repeats + 2):
    x = verts.clone().requires_grad_(True)
    t = time.perf_counter()
    loss = loss_fn(x)
    loss.backward()
    ms = (time.perf_counter() - t) * 1e3
    value = float(loss.detach())
    if r >= 2:
        times.append(ms)
times.sort()
torch_ms = times[len(times) // 2]
lemo["torch_loss"] = {"median_ms": torch_ms, "min_ms": times[0], "value": value}
lemo["loss_ratio_torch_over_lemo"] = torch_ms / lemo["loss"]["median_ms"]
lemo["loss_value_rel_diff"] = abs(value - lemo["loss"]["value"]) / max(abs(value), 1e-12)
print(json.dumps(lemo, indent=1))
