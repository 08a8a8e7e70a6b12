"""Reference for lemo-scene's SDF sampling: torch grid_sample(align_corners=True, padding_mode="border").

usage: sdf_grid_sample.py DIR
reads DIR/grid.npy [nx,ny,nz] float32, DIR/box.npy [2,3] (min; max), DIR/points.npy [N,3] float64,
DIR/weights.npy [N]; writes DIR/values.npy [N] and DIR/grad.npy [N,3] = d(sum(values*weights))/d(points).
"""
import sys
import numpy as np
import torch
import torch.nn.functional as F

d = sys.argv[1]
grid = torch.from_numpy(np.load(f"{d}/grid.npy").astype(np.float64))
box = torch.from_numpy(np.load(f"{d}/box.npy"))
pts = torch.from_numpy(np.load(f"{d}/points.npy")).requires_grad_(True)
w = torch.from_numpy(np.load(f"{d}/weights.npy"))
lo, hi = box[0], box[1]
g = 2.0 * (pts - lo) / (hi - lo) - 1.0
g = g[:, [2, 1, 0]].reshape(1, 1, 1, -1, 3)
vals = F.grid_sample(grid[None, None], g, mode="bilinear", padding_mode="border", align_corners=True).reshape(-1)
(vals * w).sum().backward()
np.save(f"{d}/values.npy", vals.detach().numpy())
np.save(f"{d}/grad.npy", pts.grad.numpy())
