"""Convert PROX-D / LEMO per-frame SMPL-X fit pickles (results/<stem>/000.pkl) to .npz.

usage: python convert_prox.py DIR [--force]

Walks DIR recursively, and for every `*.pkl` file writes the same name with `.npz` next to it:
one float64 array per dictionary entry whose value is numeric (shapes kept, e.g. [1, 63]).
Non-numeric entries are skipped with a note. Existing .npz files are kept unless --force.
PROX pickles are plain dicts of numpy arrays; Python-2 pickles are read with encoding="latin1".
Only numpy is needed (no chumpy, no torch). Writes are atomic (temporary file, then rename).
Exit status 1 if any file failed; every failure is printed with its path.
"""
import os
import pickle
import sys

import numpy as np


def load(path):
    with open(path, "rb") as f:
        try:
            return pickle.load(f)
        except UnicodeDecodeError:
            f.seek(0)
            return pickle.load(f, encoding="latin1")


def convert(path, force):
    out = path[: -len(".pkl")] + ".npz"
    if os.path.exists(out) and not force:
        return "kept"
    data = load(path)
    if not isinstance(data, dict):
        raise ValueError(f"expected a dict of arrays, got {type(data).__name__}")
    arrays = {}
    for key, val in data.items():
        try:
            arr = np.asarray(val, dtype=np.float64)
        except (TypeError, ValueError):
            print(f"{path}: skipping non-numeric entry `{key}`", file=sys.stderr)
            continue
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"entry `{key}` holds non-finite values")
        arrays[str(key)] = arr
    if not arrays:
        raise ValueError("no numeric entries")
    tmp = out + f".tmp-{os.getpid()}"
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
    os.replace(tmp, out)
    return "written"


def main(argv):
    args = [a for a in argv if not a.startswith("--")]
    force = "--force" in argv
    if len(args) != 1 or not os.path.isdir(args[0]):
        print(__doc__, file=sys.stderr)
        return 2
    counts = {"written": 0, "kept": 0, "failed": 0}
    for root, _dirs, files in os.walk(args[0]):
        for name in sorted(files):
            if not name.endswith(".pkl"):
                continue
            path = os.path.join(root, name)
            try:
                counts[convert(path, force)] += 1
            except Exception as e:  # report and continue with the other files
                counts["failed"] += 1
                print(f"{path}: {e}", file=sys.stderr)
    print(f"converted {counts['written']}, kept {counts['kept']} existing, failed {counts['failed']}")
    return 1 if counts["failed"] else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
