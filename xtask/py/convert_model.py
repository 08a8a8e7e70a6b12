"""Convert an SMPL-X (or SMPL/SMPL+H) model .pkl into the .npz layout that lemo loads.

Numeric arrays are written as they are; chumpy arrays (old SMPL pickles) are unwrapped to their
value and scipy sparse matrices densified without importing chumpy or scipy: the pickle is read
with stand-in classes for those two libraries. Object entries that are not arrays (e.g. `joint2num`
dicts) are dropped and listed.

usage: convert_model.py IN.pkl OUT.npz
"""
import os
import pickle
import sys
import tempfile

import numpy as np


class _Stub:
    """Receives the pickled state of a chumpy or scipy object."""

    def __init__(self, *args, **kwargs):
        self._args = args

    def __setstate__(self, state):
        self._state = state


class _Unpickler(pickle.Unpickler):
    def find_class(self, module, name):
        if module.startswith("chumpy") or module.startswith("scipy.sparse"):
            return type(f"{module}.{name}", (_Stub,), {"_module": module, "_name": name})
        return super().find_class(module, name)


def _state_dict(obj):
    st = getattr(obj, "_state", None)
    if isinstance(st, tuple) and len(st) == 2 and isinstance(st[1], dict):
        st = st[1]
    return st if isinstance(st, dict) else {}


def to_array(key, value):
    if isinstance(value, np.ndarray):
        return value if value.dtype != object else None
    if isinstance(value, (int, float)):
        return np.array(value)
    if isinstance(value, _Stub):
        st = _state_dict(value)
        if value._module.startswith("chumpy"):
            x = st.get("x")
            if isinstance(x, np.ndarray):
                return x
            raise SystemExit(f"{key}: chumpy object without a stored value (type {value._name}); "
                             "re-export the model with chumpy installed")
        if value._module.startswith("scipy.sparse"):
            shape = st.get("_shape") or st.get("shape")
            data, indices, indptr = st.get("data"), st.get("indices"), st.get("indptr")
            fmt = value._name[:3]
            if shape is None or data is None:
                raise SystemExit(f"{key}: unsupported scipy sparse matrix ({value._name})")
            dense = np.zeros(shape, dtype=np.float64)
            if fmt == "csc":
                for c in range(shape[1]):
                    rows = indices[indptr[c]:indptr[c + 1]]
                    dense[rows, c] = data[indptr[c]:indptr[c + 1]]
            elif fmt == "csr":
                for r in range(shape[0]):
                    cols = indices[indptr[r]:indptr[r + 1]]
                    dense[r, cols] = data[indptr[r]:indptr[r + 1]]
            elif fmt == "coo":
                dense[st["row"], st["col"]] = data
            else:
                raise SystemExit(f"{key}: unsupported scipy sparse format {value._name}")
            return dense
    return None


def main():
    if len(sys.argv) != 3:
        raise SystemExit("usage: convert_model.py IN.pkl OUT.npz")
    src, dst = sys.argv[1], sys.argv[2]
    try:
        with open(src, "rb") as fh:
            data = _Unpickler(fh, encoding="latin1").load()
    except (OSError, pickle.UnpicklingError, EOFError) as e:
        raise SystemExit(f"{src}: cannot read the pickle: {e}")
    if not isinstance(data, dict):
        raise SystemExit(f"{src}: expected a dict of model arrays, found {type(data).__name__}")
    arrays, dropped = {}, []
    for key, value in data.items():
        a = to_array(key, value)
        if a is None:
            dropped.append(key)
        else:
            arrays[key] = a
    missing = [k for k in ("v_template", "f", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table")
               if k not in arrays]
    if missing:
        raise SystemExit(f"{src}: missing model arrays: {', '.join(missing)}")
    out_dir = os.path.dirname(os.path.abspath(dst))
    fd, tmp = tempfile.mkstemp(dir=out_dir, suffix=".npz")
    os.close(fd)
    try:
        np.savez(tmp, **arrays)
        os.replace(tmp, dst)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    print(f"wrote {dst}: {len(arrays)} arrays" + (f"; dropped non-array entries: {', '.join(dropped)}" if dropped else ""))


if __name__ == "__main__":
    main()
