"""PSKL in numpy (appendix Eq. 10-11), shared by the reference script `metrics_ref.py` and the
benchmark `bench/bench_pskl.py`."""
import numpy as np

EPS = 1e-8


# ---------------------------------------------------------------- PSKL (appendix Eq. 10-11)
def mean_power_spectrum(x, fps):
    # x [N, T, M, 3] -> [E, F] mean over sequences of |FFT(acc)|^2
    n, t, m, _ = x.shape
    acc = (x[:, 2:] - 2 * x[:, 1:-1] + x[:, :-2]) * fps ** 2          # [N, L, M, 3]
    acc = acc.reshape(n, t - 2, m * 3)
    ps = np.abs(np.fft.fft(acc, axis=1)) ** 2                          # [N, E, F]
    return ps.mean(axis=0)


def normalise(ps):
    s = ps + EPS
    return s / s.sum(axis=0, keepdims=True)


def pskl(a, b, fps):
    pa = normalise(mean_power_spectrum(a, fps))
    pb = normalise(mean_power_spectrum(b, fps))
    kl = lambda p, q: np.mean(np.sum(p * np.log(p / q), axis=0))
    return kl(pa, pb), kl(pb, pa)
