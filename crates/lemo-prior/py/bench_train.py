"""PyTorch reference timing for the lemo-prior benchmark (`cargo run --release -p lemo-prior
--example bench_prior`): LEMO smoothness-prior training steps (docs/method.md §4.4: velocity image, reflect pad,
Enc/Dec, L1 + 1000·latent smoothness, Adam 1e-4) on synthetic [N,1,243,T] clips.

usage: bench_train.py BATCH STEPS T THREADS   -> prints JSON {"clips_per_s": ...}
"""
import json
import sys
import time

import torch
import torch.nn.functional as F

sys.path.insert(0, __file__.rsplit("/py/", 1)[0] + "/tests/reference")
from nets_ref import AE, smooth_loss  # noqa: E402


def main(batch, steps, t, threads):
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    m = AE(1, 64, False)
    opt = torch.optim.Adam(m.parameters(), lr=1e-4)
    data = torch.randn(batch * (steps + 1), 1, 243, t) * 0.05
    def step(i):
        x = data[i * batch:(i + 1) * batch]
        v = F.pad(x[..., 1:] - x[..., :-1], (8, 8, 1, 1), mode="reflect")
        rec, z = m(v)
        loss, _, _ = smooth_loss(rec, v, z)
        opt.zero_grad()
        loss.backward()
        opt.step()
    step(steps)  # warm-up
    t0 = time.perf_counter()
    for i in range(steps):
        step(i)
    dt = time.perf_counter() - t0
    print(json.dumps({"clips_per_s": batch * steps / dt, "seconds": dt}))


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:5]))
