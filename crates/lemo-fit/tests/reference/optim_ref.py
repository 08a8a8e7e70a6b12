"""torch.optim references for the optimiser tests: Adam trajectories and L-BFGS (strong Wolfe)
solutions on the Rosenbrock function and a random least-squares problem.

usage: optim_ref.py OUT.npz
"""
import sys

import numpy as np
import torch

torch.set_num_threads(1)
out = {}

# Adam: 30 steps on a fixed quartic, two parameter tensors
rng = np.random.default_rng(5)
a0, b0 = rng.normal(size=(4, 3)), rng.normal(size=(5,))
target = rng.normal(size=(4, 3))


def adam_trajectory(groups):
    """30 Adam steps on the quartic from (a0, b0); `groups(a, b)` gives torch's parameter groups."""
    a = torch.tensor(a0, requires_grad=True)
    b = torch.tensor(b0, requires_grad=True)
    opt = torch.optim.Adam(groups(a, b), lr=0.05)
    traj = []
    for _ in range(30):
        opt.zero_grad()
        loss = ((a - torch.tensor(target)) ** 4).sum() + (b ** 2).sum() * (a.sum() ** 2)
        loss.backward()
        opt.step()
        traj.append(np.concatenate([a.detach().numpy().ravel(), b.detach().numpy().ravel()]))
    return np.stack(traj)


out.update(adam_a0=a0, adam_b0=b0, adam_target=target,
           adam_traj=adam_trajectory(lambda a, b: [a, b]))
# two parameter groups, b's learning rate 3x a's (the fitter's `lr_scale`)
out.update(adam_groups_traj=adam_trajectory(
    lambda a, b: [{"params": [a]}, {"params": [b], "lr": 0.15}]))


def rosen(x):
    return (1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2


x = torch.tensor([-1.2, 1.0], dtype=torch.float64, requires_grad=True)
opt = torch.optim.LBFGS([x], line_search_fn="strong_wolfe", max_iter=200)


def closure():
    opt.zero_grad()
    loss = rosen(x)
    loss.backward()
    return loss


opt.step(closure)
out["rosen_x"] = x.detach().numpy()

A = rng.normal(size=(30, 8))
y = rng.normal(size=30)
w = torch.zeros(8, dtype=torch.float64, requires_grad=True)
opt = torch.optim.LBFGS([w], line_search_fn="strong_wolfe", max_iter=100)


def closure2():
    opt.zero_grad()
    loss = ((torch.tensor(A) @ w - torch.tensor(y)) ** 2).sum()
    loss.backward()
    return loss


opt.step(closure2)
out.update(ls_A=A, ls_y=y, ls_w=w.detach().numpy())
np.savez(sys.argv[1], **out)
