"""PyTorch re-expression of LEMO's prior networks and recipes, written from
docs/method.md (§3.2, §3.3, §4.1–§4.4), used by the Rust reference
tests of crates/lemo-prior. It writes inputs and expected outputs to an .npz file.

usage: nets_ref.py smooth  WEIGHTS_DIR OUT.npz   real Enc/Dec: forward on [1,1,245,135] and odd sizes,
                                                 one Adam step of the smoothness loss of docs/method.md §4.4
       nets_ref.py infill  OUT.npz               random weights: forward on [1,4,210,135] and an odd
                                                 size, one Adam step of the infilling loss of docs/method.md §4.4
       nets_ref.py vposer  OUT.npz               random VPoser v1 weights: decode and encode
       nets_ref.py vposer-ckpt OUT.pt OUT.npz    a VPoser v1 checkpoint (zip torch.save of the state
                                                 dict, `module.` prefixed) and decode outputs
       nets_ref.py energy  WEIGHTS_DIR STATS OUT.npz   E_smooth (docs/method.md §4.1) on a synthetic motion, with
                                                 its gradient w.r.t. the markers
"""
import sys

import json
import struct

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

torch.set_num_threads(2)


class EncBlock(nn.Module):
    def __init__(self, cin, cout, downsample):
        super().__init__()
        self.main = nn.Sequential(nn.Conv2d(cin, cout, 3, 1, 1), nn.LeakyReLU(0.2),
                                  nn.Conv2d(cout, cout, 3, 1, 1), nn.LeakyReLU(0.2))
        self.downsample = downsample

    def forward(self, x):
        x = self.main(x)
        return F.max_pool2d(x, 3, 2, 1) if self.downsample else x


class DecBlock(nn.Module):
    def __init__(self, cin, cout, stride, last):
        super().__init__()
        self.deconv1 = nn.ConvTranspose2d(cin, cout, 3, stride, 1)
        self.deconv2 = nn.ConvTranspose2d(cout, cout, 3, 1, 1)
        self.last = last

    def forward(self, x, size):
        x = F.leaky_relu(self.deconv1(x, output_size=size), 0.2)
        x = self.deconv2(x)
        return x if self.last else F.leaky_relu(x, 0.2)


def plan(cin, z):
    c2, c3 = (64, 64) if z == 64 else (128, 256)
    return [(cin, 32), (32, 64), (64, c2), (c2, c3), (c3, z)], [(z, c3), (c3, c2), (c2, 64), (64, 32), (32, 1)]


class AE(nn.Module):
    """Both LEMO autoencoders: downsample=False is AE_sep.Enc+Dec, True is AE.AE."""

    def __init__(self, cin, z, downsample):
        super().__init__()
        enc, dec = plan(cin, z)
        s = 2 if downsample else 1
        for i, (a, b) in enumerate(enc):
            setattr(self, f"enc_blc{i + 1}", EncBlock(a, b, downsample))
        for i, (a, b) in enumerate(dec):
            setattr(self, f"dec_blc{i + 1}", DecBlock(a, b, s, i == 4))

    def encode(self, x):
        sizes = []
        for i in range(5):
            sizes.append(x.shape[2:])
            x = getattr(self, f"enc_blc{i + 1}")(x)
        return x, sizes

    def decode(self, z, sizes):
        for i in range(5):
            z = getattr(self, f"dec_blc{i + 1}")(z, sizes[4 - i])
        return z

    def forward(self, x):
        z, sizes = self.encode(x)
        return self.decode(z, sizes), z


def smooth_loss(rec, v, z):
    rec_l = (rec - v).abs().mean()
    zs = ((z[..., 1:] - z[..., :-1]) ** 2).mean()
    return rec_l + 1000.0 * zs, rec_l, zs


def infill_loss(out, y):
    body = (out[:, 0, 0:205] - y[:, 0, 0:205]).abs().mean()
    d_out = out[:, 0, 0:205, 1:] - out[:, 0, 0:205, :-1]
    d_y = y[:, 0, 0:205, 1:] - y[:, 0, 0:205, :-1]
    vel = (d_out - d_y).abs().mean()
    cont = F.binary_cross_entropy_with_logits(out[:, 0, 205:210], y[:, 0, 205:210])
    return 10.0 * body + 10.0 * vel + cont, body, vel, cont


def sd_out(model, prefix=""):
    return {prefix + k: v.detach().numpy().copy() for k, v in model.state_dict().items()
            if not k.endswith("num_batches_tracked")}


def adam_step(model, loss, out, lr=1e-4):
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    opt.zero_grad()
    loss.backward()
    for k, p in model.named_parameters():
        out["grad." + k] = p.grad.detach().numpy().copy()
    opt.step()
    out.update(sd_out(model, "after."))


SAFETENSORS_DTYPES = {"F16": np.float16, "F32": np.float32, "F64": np.float64, "I64": np.int64, "I32": np.int32}


def read_safetensors(path):
    """Tensors of a .safetensors file (8-byte little-endian header size, JSON header, raw data)."""
    with open(path, "rb") as f:
        data = f.read()
    n = struct.unpack("<Q", data[:8])[0]
    header = json.loads(data[8:8 + n])
    out = {}
    for k, v in header.items():
        if k == "__metadata__":
            continue
        a, b = v["data_offsets"]
        arr = np.frombuffer(data[8 + n + a:8 + n + b], dtype=SAFETENSORS_DTYPES[v["dtype"]])
        out[k] = arr.reshape(v["shape"]).astype(np.float32 if v["dtype"] == "F16" else arr.dtype)
    return out


def load_npz_into(model, files):
    """Loads .npz or .safetensors state-dict files (keys = parameter names) into `model`."""
    sd = {}
    for f in files:
        z = read_safetensors(f) if str(f).endswith(".safetensors") else np.load(f)
        sd.update({k: torch.from_numpy(np.array(z[k])) for k in z.keys()})
    model.load_state_dict(sd, strict=True)


def cmd_smooth(wdir, out_path):
    torch.manual_seed(0)
    m = AE(1, 64, False)
    load_npz_into(m, [f"{wdir}/Enc_last_model.safetensors", f"{wdir}/Dec_last_model.safetensors"])
    out = {}
    g = torch.Generator().manual_seed(1)
    for name, shape in [("real", (1, 1, 245, 135)), ("odd", (2, 1, 37, 23))]:
        x = torch.randn(shape, generator=g) * 0.05
        with torch.no_grad():
            rec, z = m(x)
        out[f"{name}.x"], out[f"{name}.z"], out[f"{name}.rec"] = x.numpy(), z.numpy(), rec.numpy()
    x = torch.randn((1, 1, 245, 40), generator=g) * 0.05
    rec, z = m(x)
    loss, rec_l, zs = smooth_loss(rec, x, z)
    out["train.x"] = x.numpy()
    out["train.loss"] = np.array([loss.item(), rec_l.item(), zs.item()], np.float64)
    adam_step(m, loss, out)
    np.savez(out_path, **out)


def cmd_infill(out_path):
    torch.manual_seed(3)
    m = AE(4, 256, True)
    out = sd_out(m, "init.")
    g = torch.Generator().manual_seed(4)
    for name, shape in [("real", (1, 4, 210, 135)), ("odd", (1, 4, 37, 61))]:
        x = torch.randn(shape, generator=g)
        with torch.no_grad():
            rec, z = m(x)
        out[f"{name}.x"], out[f"{name}.z"], out[f"{name}.rec"] = x.numpy(), z.numpy(), rec.numpy()
    # one training step: unmasked target image, channel 0 masked (markers 5 and 16, contacts 204/206)
    img = torch.randn((1, 4, 208, 119), generator=g)
    img[:, 0, 204:208] = (torch.rand((1, 4, 119), generator=g) > 0.5).float()
    xm = img.clone()
    for k in (5, 16):
        xm[:, 0, 3 + 3 * k:6 + 3 * k] = 0.0
    xm[:, 0, 204] = 0.0
    xm[:, 0, 206] = 0.0
    xp = F.pad(xm, (8, 8, 1, 1), mode="reflect")
    yp = F.pad(img, (8, 8, 1, 1), mode="reflect")
    rec, _ = m(xp)
    loss, body, vel, cont = infill_loss(rec, yp)
    out["train.x"], out["train.y"] = xp.numpy(), yp.numpy()
    out["train.loss"] = np.array([loss.item(), body.item(), vel.item(), cont.item()], np.float64)
    adam_step(m, loss, out)
    np.savez(out_path, **out)


class VPoserV1(nn.Module):
    def __init__(self, n=512, zd=32, nj=21):
        super().__init__()
        self.nj = nj
        self.bodyprior_enc_bn1 = nn.BatchNorm1d(nj * 3)
        self.bodyprior_enc_fc1 = nn.Linear(nj * 3, n)
        self.bodyprior_enc_bn2 = nn.BatchNorm1d(n)
        self.bodyprior_enc_fc2 = nn.Linear(n, n)
        self.bodyprior_enc_mu = nn.Linear(n, zd)
        self.bodyprior_enc_logvar = nn.Linear(n, zd)
        self.bodyprior_dec_fc1 = nn.Linear(zd, n)
        self.bodyprior_dec_fc2 = nn.Linear(n, n)
        self.bodyprior_dec_out = nn.Linear(n, nj * 6)

    def encode(self, pose):
        h = F.leaky_relu(self.bodyprior_enc_fc1(self.bodyprior_enc_bn1(pose)), 0.2)
        h = F.leaky_relu(self.bodyprior_enc_fc2(self.bodyprior_enc_bn2(h)), 0.2)
        return self.bodyprior_enc_mu(h), F.softplus(self.bodyprior_enc_logvar(h))

    def decode(self, z):
        h = F.leaky_relu(self.bodyprior_dec_fc1(z), 0.2)
        h = F.leaky_relu(self.bodyprior_dec_fc2(h), 0.2)
        r6 = self.bodyprior_dec_out(h).reshape(-1, 3, 2)  # column 0 = elements 0, 2, 4
        b1 = F.normalize(r6[:, :, 0], dim=1)
        b2 = F.normalize(r6[:, :, 1] - (b1 * r6[:, :, 1]).sum(1, keepdim=True) * b1, dim=1)
        b3 = torch.cross(b1, b2, dim=1)
        return torch.stack([b1, b2, b3], dim=-1).reshape(z.shape[0], self.nj, 3, 3)


def matrot_to_aa_log(r):
    """Log map (f64): angle from the trace, axis from the skew part (generic angles only)."""
    r = r.double()
    cos = ((r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2]) - 1) / 2
    ang = torch.acos(cos.clamp(-1, 1))
    w = torch.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1)
    return w / (2 * torch.sin(ang)).unsqueeze(-1) * ang.unsqueeze(-1)


def cmd_vposer(out_path):
    torch.manual_seed(5)
    m = VPoserV1()
    with torch.no_grad():
        for bn in (m.bodyprior_enc_bn1, m.bodyprior_enc_bn2):
            bn.running_mean.uniform_(-0.3, 0.3)
            bn.running_var.uniform_(0.5, 2.0)
            bn.weight.uniform_(0.5, 1.5)
            bn.bias.uniform_(-0.2, 0.2)
    m.eval()
    out = sd_out(m, "init.")
    z = torch.randn(7, 32) * 3.0
    pose = torch.randn(5, 63) * 0.5
    with torch.no_grad():
        rm = m.decode(z)
        mu, sig = m.encode(pose)
    out.update({"z": z.numpy(), "matrot": rm.numpy(), "aa": matrot_to_aa_log(rm).reshape(7, 63).numpy(),
                "pose": pose.numpy(), "mu": mu.numpy(), "sigma": sig.numpy()})
    np.savez(out_path, **out)


def cmd_vposer_ckpt(pt_path, out_path):
    torch.manual_seed(6)
    m = VPoserV1().eval()
    torch.save({"module." + k: v for k, v in m.state_dict().items()}, pt_path)
    z = torch.randn(4, 32)
    with torch.no_grad():
        rm = m.decode(z)
    np.savez(out_path, z=z.numpy(), matrot=rm.numpy())


def e_smooth(enc, markers, joints, xmean, xstd):
    """E_smooth, docs/method.md §4.1."""
    j0 = joints[0].detach()
    x = j0[2] - j0[1]
    x = torch.stack([x[0], x[1], torch.zeros_like(x[2])])
    x = x / x.norm()
    zax = torch.tensor([0.0, 0.0, 1.0])
    y = torch.cross(zax, x, dim=0)
    y = y / y.norm()
    r = torch.stack([x, y, zax], 1)
    o = markers[0, 0].detach()
    t = markers.shape[0]
    loc = ((markers - o) @ r).reshape(t, 243)
    loc = (loc - xmean) / xstd
    img = loc.T[None, None]
    v = img[..., 1:] - img[..., :-1]
    v = F.pad(v, (8, 8, 1, 1), mode="reflect")
    zl, _ = enc.encode(v)
    return ((zl[..., 1:] - zl[..., :-1]) ** 2).mean()


def cmd_energy(wdir, stats, out_path):
    m = AE(1, 64, False)
    load_npz_into(m, [f"{wdir}/Enc_last_model.safetensors", f"{wdir}/Dec_last_model.safetensors"])
    for p in m.parameters():
        p.requires_grad_(False)
    s = np.load(stats)
    xmean = torch.from_numpy(s["Xmean"].reshape(243).astype(np.float32))
    xstd = torch.from_numpy(np.asarray(s["Xstd"], np.float32).reshape(243))
    g = torch.Generator().manual_seed(7)
    t = 30
    base = torch.randn((1, 81, 3), generator=g) * 0.3 + torch.tensor([1.0, 2.0, 1.0])
    walk = torch.linspace(0, 1, t)[:, None, None] * torch.tensor([0.8, 0.3, 0.0])
    markers = (base + walk + 0.01 * torch.randn((t, 81, 3), generator=g)).requires_grad_(True)
    joints = torch.randn((t, 25, 3), generator=g) * 0.2 + torch.tensor([1.0, 2.0, 1.0])
    e = e_smooth(m, markers, joints, xmean, xstd)
    e.backward()
    np.savez(out_path, markers=markers.detach().numpy(), joints=joints.numpy(),
             e_smooth=np.array(e.item(), np.float64), grad=markers.grad.numpy())


def cmd_legacy_pickle(src, dst):
    """Writes the tensors of a .safetensors file as a pre-1.6 `torch.save` pickle (the format of
    LEMO's released `Enc_last_model.pkl`), for the converter's test."""
    from collections import OrderedDict
    sd = OrderedDict((k, torch.from_numpy(np.array(v))) for k, v in sorted(read_safetensors(src).items()))
    torch.save(sd, dst, _use_new_zipfile_serialization=False)


if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "smooth":
        cmd_smooth(sys.argv[2], sys.argv[3])
    elif cmd == "infill":
        cmd_infill(sys.argv[2])
    elif cmd == "vposer":
        cmd_vposer(sys.argv[2])
    elif cmd == "vposer-ckpt":
        cmd_vposer_ckpt(sys.argv[2], sys.argv[3])
    elif cmd == "energy":
        cmd_energy(sys.argv[2], sys.argv[3], sys.argv[4])
    elif cmd == "legacy-pickle":
        cmd_legacy_pickle(sys.argv[2], sys.argv[3])
    else:
        sys.exit(f"unknown command {cmd}")
