"""PSKL benchmark: numpy reference against lemo-metrics in the same run.

Usage: bench_pskl.py [--n 1000] [--t 120] [--m 67] [--repeats 3] [--workdir DIR] [--bin PATH]

Generates two random datasets [N, T, M, 3] (seeded; smooth random walks, float64), times the numpy
implementation of appendix Eq. 10-11 (the same formulas as tests/reference/metrics_ref.py), runs the
Rust driver (examples/bench_pskl.rs; built with cargo unless --bin is given) on the same files,
checks that both give the same PSKL within 1e-6 relative, and prints a JSON summary with the ratio.
Timings exclude reading the input files (the Rust driver reports its load time separately).
Needs ~1 GB of memory at the default size.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "reference"))
from pskl_ref import pskl  # noqa: E402  (the reference's PSKL, timed here)


def pskl_numpy(a, b, fps):
    ab, ba = pskl(a, b, fps)
    return float(ab), float(ba)


def rust_binary(root):
    cmd = ["cargo", "build", "--release", "-p", "lemo-metrics", "--example", "bench_pskl", "--message-format=json"]
    res = subprocess.run(cmd, cwd=root, check=True, stdout=subprocess.PIPE, text=True)
    for line in res.stdout.splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg.get("target", {}).get("name") == "bench_pskl" and msg.get("executable"):
            return msg["executable"]
    sys.exit("could not find the bench_pskl executable in cargo's output")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--t", type=int, default=120)
    ap.add_argument("--m", type=int, default=67)
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workdir")
    ap.add_argument("--bin")
    args = ap.parse_args()
    root = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
    exe = args.bin or rust_binary(root)

    rng = np.random.default_rng(7)
    shape = (args.n, args.t, args.m, 3)
    a = np.cumsum(rng.normal(size=shape) * 0.01, axis=1)
    b = np.cumsum(np.cumsum(rng.normal(size=shape) * 0.002, axis=1), axis=1) + rng.normal(size=shape) * 0.003

    with tempfile.TemporaryDirectory(dir=args.workdir) as tmp:
        pa, pb = os.path.join(tmp, "a.npy"), os.path.join(tmp, "b.npy")
        np.save(pa, a)
        np.save(pb, b)
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            ref = pskl_numpy(a, b, args.fps)
            times.append(time.perf_counter() - t0)
        del a, b
        res = subprocess.run([exe, pa, pb, "--fps", str(args.fps), "--repeats", str(args.repeats)],
                             check=True, stdout=subprocess.PIPE, text=True)
        rust = json.loads(res.stdout)

    for name, r, n in (("pskl_ab", rust["pskl_ab"], ref[0]), ("pskl_ba", rust["pskl_ba"], ref[1])):
        if abs(r - n) > 1e-6 * abs(n):
            sys.exit(f"MISMATCH {name}: rust {r} numpy {n}")
    times.sort()
    out = {
        "shape": list(shape),
        "numpy_min_s": times[0],
        "rust_min_s": rust["min_s"],
        "rust_median_s": rust["median_s"],
        "rust_threads": rust["threads"],
        "speedup_vs_numpy": times[0] / rust["min_s"],
        "pskl_ab": rust["pskl_ab"],
        "pskl_ba": rust["pskl_ba"],
        "numpy_pskl_ab": ref[0],
        "numpy_pskl_ba": ref[1],
        "numpy_version": np.__version__,
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
