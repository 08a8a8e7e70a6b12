"""Write an SMPL-style model .pkl in the layout of the official files (some arrays as chumpy
objects, J_regressor as a scipy CSC matrix, a `joint2num` dict) and the same arrays as a plain
.npz, to test `xtask/py/convert_model.py` without chumpy or scipy installed.

usage: make_pkl.py MODEL.npz OUT.pkl
"""
import pickle
import sys
import types

import numpy as np


def fake_module(name, cls_name, cls):
    parts = name.split(".")
    for i in range(1, len(parts)):
        sys.modules.setdefault(".".join(parts[:i]), types.ModuleType(".".join(parts[:i])))
    mod = types.ModuleType(name)
    cls.__module__ = name
    cls.__qualname__ = cls_name
    setattr(mod, cls_name, cls)
    sys.modules[name] = mod
    return cls


class Ch:
    def __init__(self, x):
        self.x = x


class csc_matrix:
    def __init__(self, dense):
        self._shape = dense.shape
        cols = [np.nonzero(dense[:, c])[0] for c in range(dense.shape[1])]
        self.indices = np.concatenate(cols).astype(np.int32)
        self.indptr = np.concatenate([[0], np.cumsum([len(c) for c in cols])]).astype(np.int32)
        self.data = np.concatenate([dense[c, i] for i, c in enumerate(cols)])
        self.format = "csc"


fake_module("chumpy.ch", "Ch", Ch)
fake_module("scipy.sparse._csc", "csc_matrix", csc_matrix)

src, out = sys.argv[1], sys.argv[2]
z = dict(np.load(src, allow_pickle=True))
d = {k: v for k, v in z.items() if v.dtype != object}
d["shapedirs"] = Ch(d["shapedirs"])
d["posedirs"] = Ch(d["posedirs"])
d["J_regressor"] = csc_matrix(d["J_regressor"])
d["joint2num"] = {"pelvis": 0}
with open(out, "wb") as fh:
    pickle.dump(d, fh, protocol=2)
