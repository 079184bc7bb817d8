#!/usr/bin/python3
"""Writes the Amorpheus parity fixture (tests/data/amorpheus/) with PyTorch 1.13.

The module is the Amorpheus actor/critic of policy/amorpheus.h written with torch.nn, with the
authors' parameter names (encoder, transformer_encoder, decoder). Weights are drawn U(-0.5, 0.5)
(not the default init: every path gets exercised), in float64; the test compares outputs, every
parameter gradient and the input gradients. Run from the repository root:
    /usr/bin/python3 tests/data/make_amorpheus_fixture.py
"""
import json, math, os, struct, sys

import torch
import torch.nn as nn

OBS = 19  # observation values per body (docs/benchmark.md, Observations)


class Amorpheus(nn.Module):
    def __init__(s, critic, d, heads, ff, layers):
        super().__init__()
        s.critic, s.d = critic, d
        s.inp = OBS + (1 if critic else 0)
        s.encoder = nn.Linear(s.inp, d)
        layer = nn.TransformerEncoderLayer(d, heads, ff, dropout=0.0)
        s.transformer_encoder = nn.TransformerEncoder(layer, layers, norm=nn.LayerNorm(d),
                                                      enable_nested_tensor=False)
        s.decoder = nn.Linear(d + s.inp, 1)

    def forward(s, state, motor_body, action=None):
        B, nb = state.shape[0], state.shape[1] // OBS
        x = state.view(B, nb, OBS)
        if s.critic:  # the body's action as its 20th input; bodies without a motor get 0
            a = torch.zeros(B, nb, 1, dtype=state.dtype)
            a[:, motor_body, 0] = action
            x = torch.cat([x, a], -1)
        src = x.transpose(0, 1)                                 # [N_B, B, in]
        h = s.transformer_encoder(s.encoder(src) * math.sqrt(s.d))
        z = s.decoder(torch.cat([h, src], -1)).squeeze(-1).t()  # [B, N_B]
        out = z[:, motor_body]                                  # [B, N_A]
        return out if s.critic else torch.tanh(out)


def save_safetensors(path, tensors, meta=None):
    header, blobs, off = {}, [], 0
    for name, t in tensors.items():
        t = t.detach().contiguous()
        dt = {torch.float64: "F64", torch.int64: "I64"}[t.dtype]
        b = t.numpy().tobytes()
        header[name] = {"dtype": dt, "shape": list(t.shape), "data_offsets": [off, off + len(b)]}
        blobs.append(b)
        off += len(b)
    if meta:
        header["__metadata__"] = {k: str(v) for k, v in meta.items()}
    h = json.dumps(header).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(h)))
        f.write(h)
        for b in blobs:
            f.write(b)


def main(out):
    os.makedirs(out, exist_ok=True)
    torch.manual_seed(0)
    cfg = dict(d=16, heads=2, ff=24, layers=2)
    # A 6-body tree: torso 0 with two chains (1-2, 3-4) and a leaf 5 on the torso.
    parent = torch.tensor([-1, 0, 1, 0, 3, 0], dtype=torch.int64)
    motor_body = torch.tensor([1, 2, 3, 4, 5], dtype=torch.int64)
    B, ns, na = 3, OBS * len(parent), len(motor_body)
    for kind in ("actor", "critic"):
        m = Amorpheus(kind == "critic", **cfg).double()
        with torch.no_grad():
            for p in m.parameters():
                p.uniform_(-0.5, 0.5)
        state = torch.randn(B, ns, dtype=torch.float64, requires_grad=True)
        action = (torch.rand(B, na, dtype=torch.float64) * 2 - 1).requires_grad_(True)
        y = m(state, motor_body, action if kind == "critic" else None)
        cot = torch.randn_like(y)
        m.zero_grad()
        (y * cot).sum().backward()
        save_safetensors(f"{out}/{kind}_weights.safetensors", dict(m.state_dict()),
                         meta=dict(model="amorpheus", kind=kind, **{"in": OBS}, **cfg))
        io = dict(parent=parent, motor_body=motor_body, state=state, output=y, cotangent=cot,
                  grad_state=state.grad)
        if kind == "critic":
            io.update(action=action, grad_action=action.grad)
        save_safetensors(f"{out}/{kind}_io.safetensors", io)
        save_safetensors(f"{out}/{kind}_grads.safetensors",
                         {n: p.grad for n, p in m.named_parameters()})
    print("fixture written to", out)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "amorpheus"))
