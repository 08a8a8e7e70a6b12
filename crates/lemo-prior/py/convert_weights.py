"""Convert a PyTorch checkpoint (LEMO's legacy pre-1.6 `torch.save` pickles such as
`Enc_last_model.pkl` / `Dec_last_model.pkl`, a VPoser v1.0 snapshot `.pt`, or any file holding a
state dict) into a `.safetensors` file that `lemo-prior` loads. Tensor names are kept (a leading
`module.` from DataParallel is removed); float16/float32 become F32, float64 stays F64, integer
buffers (e.g. `num_batches_tracked`) become I64.

usage: python convert_weights.py IN.pkl OUT.safetensors

The safetensors file is written directly (8-byte little-endian header length, JSON header, raw
little-endian data), so only torch and numpy are needed. The output is written atomically.
"""
import json
import os
import struct
import sys

import numpy as np
import torch


def state_dict_of(obj, path):
    if isinstance(obj, torch.nn.Module):
        return obj.state_dict()
    if isinstance(obj, dict):
        for key in ("state_dict", "model_state_dict", "model"):
            if key in obj and isinstance(obj[key], dict):
                return obj[key]
        if all(torch.is_tensor(v) for v in obj.values()):
            return obj
    sys.exit(f"{path}: no state dict found (got {type(obj).__name__})")


def main(src, dst):
    try:
        obj = torch.load(src, map_location="cpu", weights_only=False)
    except Exception as e:  # noqa: BLE001 - report any loading failure with the file name
        sys.exit(f"{src}: cannot be read by torch.load: {e}")
    sd = state_dict_of(obj, src)
    header, blobs, offset = {}, [], 0
    for name in sorted(sd):
        t = sd[name]
        if not torch.is_tensor(t):
            sys.exit(f"{src}: entry {name!r} is not a tensor ({type(t).__name__})")
        key = name[len("module."):] if name.startswith("module.") else name
        if t.is_floating_point():
            arr, dt = (t.double().numpy(), "F64") if t.dtype == torch.float64 else (t.float().numpy(), "F32")
        else:
            arr, dt = t.long().numpy(), "I64"
        data = np.ascontiguousarray(arr).astype(arr.dtype.newbyteorder("<"), copy=False).tobytes()
        header[key] = {"dtype": dt, "shape": list(arr.shape), "data_offsets": [offset, offset + len(data)]}
        blobs.append(data)
        offset += len(data)
    header["__metadata__"] = {"source": os.path.basename(src), "format": "pt"}
    hb = json.dumps(header, separators=(",", ":")).encode()
    hb += b" " * ((8 - len(hb) % 8) % 8)
    tmp = f"{dst}.tmp-{os.getpid()}"
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(hb)))
        f.write(hb)
        for b in blobs:
            f.write(b)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, dst)
    print(f"{dst}: {len(blobs)} tensors, {sum(int(np.prod(v['shape'])) for k, v in header.items() if k != '__metadata__')} values")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: convert_weights.py IN.pkl OUT.safetensors")
    main(sys.argv[1], sys.argv[2])
