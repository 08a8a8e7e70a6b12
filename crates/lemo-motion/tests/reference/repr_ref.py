"""Independent numpy reference of LEMO's clip representations, written from
docs/method.md §3.2-§3.4 (not from the Rust code, not from LEMO's code).

usage: repr_ref.py IN.npz OUT.npz GLOBAL_STATS.npz LOCAL_STATS.npz [--bench REPEATS]

IN.npz holds clips: `markers81_<i>` [T,81,3], `pelvis_<i>` [T,3], `hips0_<i>` [2,3] (left, right hip
of frame 0), Z-up world, for i in range(`count`). OUT.npz receives, per clip and for
facing in (smooth, raw): the canonical global markers, their velocity image and padded image,
the local 4-channel raw / normalised / padded images, contacts, rot_0_pivot, z_transl and the
decoded points. With --bench, prints the seconds per pass over all clips (both representations,
smoothed facing): the best wall time of REPEATS passes and the mean thread CPU time.
"""
import sys
import time
import numpy as np

LHEE, RHEE, LTOE, RTOE = 16, 47, 30, 60
LSHO, RSHO, LTHI, RTHI = 26, 56, 27, 57


def gaussian_filter1d_nearest(x, sigma, truncate=4.0):
    """scipy.ndimage.gaussian_filter1d(x, sigma, axis=0, mode='nearest', truncate=4.0)."""
    radius = int(truncate * float(sigma) + 0.5)
    k = np.arange(-radius, radius + 1)
    w = np.exp(-0.5 / (sigma * sigma) * k ** 2)
    w = w / w.sum()
    pad = np.concatenate([np.repeat(x[:1], radius, axis=0), x, np.repeat(x[-1:], radius, axis=0)], axis=0)
    out = np.zeros_like(x, dtype=np.float64)
    for i, wi in enumerate(w[::-1]):  # correlate with the reversed kernel (symmetric anyway)
        out += wi * pad[i:i + x.shape[0]]
    return out


def canonical(lhip, rhip, origin):
    x = rhip - lhip
    x = np.array([x[0], x[1], 0.0])
    x = x / np.linalg.norm(x)
    z = np.array([0.0, 0.0, 1.0])
    y = np.cross(z, x)
    y = y / np.linalg.norm(y)
    R = np.stack([x, y, z], axis=1)
    return R, origin


def reflect_pad(img, left, right, top, bottom):
    """torch.nn.functional.pad(img, (left, right, top, bottom), mode='reflect') for [C,H,W]."""
    return np.pad(img, ((0, 0), (top, bottom), (left, right)), mode="reflect")


def global_markers(markers, lhip, rhip, xmean, xstd):
    R, o = canonical(lhip, rhip, markers[0, 0])
    can = (markers - o) @ R
    T = can.shape[0]
    X = can.reshape(T, -1)
    Xn = (X - xmean.reshape(1, -1)) / xstd.reshape(1, -1)
    img = Xn.T[None]  # [1, 243, T]
    vel = img[:, :, 1:] - img[:, :, :-1]
    return can, vel, reflect_pad(vel, 8, 8, 1, 1)


def rz(a, x, y):
    c, s = np.cos(a), np.sin(a)
    return c * x - s * y, s * x + c * y


def local_markers(pelvis, markers67, lhip, rhip, stats, smooth):
    R, o = canonical(lhip, rhip, pelvis[0])
    P = np.concatenate([pelvis[:, None], markers67], axis=1)
    P = (P - o) @ R  # [T, 68, 3]
    T = P.shape[0]
    # contacts
    feet = np.array([LHEE, RHEE, LTOE, RTOE]) + 1
    f = P[:, feet]
    speed = np.linalg.norm(f[1:] - f[:-1], axis=-1) * 30.0
    z_thr = P[:, 1:, 2].min() + 0.10
    contact = (speed < 0.22) & (f[:-1, :, 2] < z_thr)  # [T-1, 4]
    # floor
    z_transl = P[:, :, 2].min()
    P = P.copy()
    P[:, :, 2] -= z_transl
    r = P[:, 0, :2]
    w = r[1:] - r[:-1]
    a = (P[:, RSHO + 1] - P[:, LSHO + 1]) + (P[:, RTHI + 1] - P[:, LTHI + 1])
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    fwd = np.stack([-a[:, 1], a[:, 0], np.zeros(T)], axis=-1)
    if smooth:
        fwd = gaussian_filter1d_nearest(fwd, 20.0)
    fwd = fwd / np.linalg.norm(fwd, axis=-1, keepdims=True)
    psi = np.arctan2(-fwd[:, 0], fwd[:, 1])
    lx, ly = rz(-psi[:, None], P[:, :, 0] - r[:, None, 0], P[:, :, 1] - r[:, None, 1])
    L = np.stack([lx, ly, P[:, :, 2]], axis=-1)[:-1]  # [T-1, 68, 3]
    vx, vy = rz(-psi[1:], w[:, 0], w[:, 1])
    d = psi[1:] - psi[:-1]
    om = np.arctan2(np.sin(d), np.cos(d))
    ch0 = np.concatenate([L.reshape(T - 1, -1), contact.astype(np.float64)], axis=1)  # [T-1, 208]
    rows = ch0.shape[1]
    raw = np.stack([ch0, np.repeat(vx[:, None], rows, 1), np.repeat(vy[:, None], rows, 1), np.repeat(om[:, None], rows, 1)])
    raw = raw.transpose(0, 2, 1)  # [4, 208, T-1]
    nrm = raw.copy()
    nrm[0] = (raw[0] - stats["Xmean_local"][:, None]) / stats["Xstd_local"][:, None]
    nrm[1:3] = (raw[1:3] - stats["Xmean_global_xy"]) / stats["Xstd_global_xy"]
    nrm[3] = (raw[3] - stats["Xmean_global_r"]) / stats["Xstd_global_r"]
    return dict(raw=raw, nrm=nrm, pad=reflect_pad(nrm, 8, 8, 1, 1), contact=contact, psi0=psi[0], z_transl=z_transl, R=R, o=o)


def decode(nrm, psi0, stats):
    ch0 = nrm[0] * stats["Xstd_local"][:, None] + stats["Xmean_local"][:, None]
    vx = nrm[1, 0] * stats["Xstd_global_xy"] + stats["Xmean_global_xy"]
    vy = nrm[2, 0] * stats["Xstd_global_xy"] + stats["Xmean_global_xy"]
    om = nrm[3, 0] * stats["Xstd_global_r"] + stats["Xmean_global_r"]
    W = ch0.shape[1]
    L = ch0[:204].T.reshape(W, 68, 3)
    psi = psi0 + np.concatenate([[0.0], np.cumsum(om)[:-1]])  # heading of frame t
    psi_next = psi0 + np.cumsum(om)  # heading of frame t+1
    dx, dy = rz(psi_next, vx, vy)
    tx = np.concatenate([[0.0], np.cumsum(dx)[:-1]])
    ty = np.concatenate([[0.0], np.cumsum(dy)[:-1]])
    gx, gy = rz(psi[:, None], L[:, :, 0], L[:, :, 1])
    G = np.stack([gx + tx[:, None], gy + ty[:, None], L[:, :, 2]], axis=-1)
    return G, ch0[204:].T > 0.5


def main():
    inp, outp, gpath, lpath = sys.argv[1:5]
    g = np.load(gpath)
    xmean, xstd = g["Xmean"].astype(np.float64), g["Xstd"].astype(np.float64)
    ls = {k: np.asarray(v, dtype=np.float64) for k, v in np.load(lpath).items()}
    d = np.load(inp)
    n = int(d["count"])
    clips = [(d[f"markers81_{i}"], d[f"pelvis_{i}"], d[f"hips0_{i}"]) for i in range(n)]
    if "--bench" in sys.argv:
        reps = int(sys.argv[sys.argv.index("--bench") + 1])
        best = float("inf")
        cpu0 = time.thread_time()
        for _ in range(reps):
            t0 = time.perf_counter()
            for m81, pel, hips in clips:
                global_markers(m81, hips[0], hips[1], xmean, xstd)
                local_markers(pel, m81[:, :67], hips[0], hips[1], ls, True)
            best = min(best, time.perf_counter() - t0)
        cpu = (time.thread_time() - cpu0) / reps
        print(f"python_seconds_per_pass {best:.6f}")
        print(f"python_cpu_seconds_per_pass {cpu:.6f}")
        return
    out = {}
    for i, (m81, pel, hips) in enumerate(clips):
        can, vel, pad = global_markers(m81, hips[0], hips[1], xmean, xstd)
        out[f"g_can_{i}"], out[f"g_vel_{i}"], out[f"g_pad_{i}"] = can, vel, pad
        for tag, sm in (("smooth", True), ("raw", False)):
            r = local_markers(pel, m81[:, :67], hips[0], hips[1], ls, sm)
            G, c = decode(r["nrm"], r["psi0"], ls)
            for k in ("raw", "nrm", "pad", "contact"):
                out[f"l_{tag}_{k}_{i}"] = r[k]
            out[f"l_{tag}_psi0_{i}"] = np.array(r["psi0"])
            out[f"l_{tag}_ztransl_{i}"] = np.array(r["z_transl"])
            out[f"l_{tag}_decoded_{i}"] = G
            out[f"l_{tag}_decoded_contact_{i}"] = c
            # decoded back to the world
            Gw = G.copy()
            Gw[:, :, 2] += r["z_transl"]
            out[f"l_{tag}_decoded_world_{i}"] = Gw @ r["R"].T + r["o"]
    np.savez(outp, **out)


if __name__ == "__main__":
    main()
