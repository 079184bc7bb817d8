"""The AnyMorph actor in PyTorch, loaded with anymorph's weights by name, checked against
anymorph's own forward pass on real observations; then the other way: weights changed in
PyTorch go back into anymorph with load_state_dict and the two still agree.

    PYTHONPATH=build/python /usr/bin/python3 examples/torch_interop.py [--actor FILE] [--morph NAME]

Exits 1 when the outputs differ by more than --tol. The architecture (docs/method.md, Actor):
  obs tokens  [E_obs(id_i) ; phi(s_i)] -> obs_proj -> obs_norm -> encoder -> memory
  act tokens  [E_act(id_j)]            -> act_proj -> act_norm -> decoder(memory)
  head        Linear([E_act(id_j) ; decoder_out_j]) -> tanh
  phi(x) = [cos(k_0 x), sin(k_0 x), ...], k_i = 0.1 * 10^(4 i / (M/2 - 1)), i < M/2
with torch.nn.Transformer's post-norm layers (ReLU, no dropout, final norms).
"""

import argparse
import math
import os
import sys

import numpy as np
import torch
import torch.nn as nn

import anymorph

HERE = os.path.dirname(os.path.abspath(__file__))


class AnyMorphActor(nn.Module):
    """The actor, its parameters named as anymorph's safetensors names them."""

    def __init__(self, V_obs, V_act, D, M, d, heads, ff, layers, obs_k_max=1000.0):
        super().__init__()
        self.M = M
        self.obs_k_max = obs_k_max
        self.obs_embedding = nn.Embedding(V_obs, D)
        self.act_embedding = nn.Embedding(V_act, D)
        self.obs_proj = nn.Linear(D + M, d)
        self.act_proj = nn.Linear(D, d)
        self.obs_norm = nn.LayerNorm(d)
        self.act_norm = nn.LayerNorm(d)
        self.transformer = nn.Transformer(d_model=d, nhead=heads, dim_feedforward=ff,
                                          dropout=0.0, num_encoder_layers=layers,
                                          num_decoder_layers=layers)
        self.head = nn.Linear(D + d, 1)

    def phi(self, x):
        # The argument k x in double, as anymorph forms it (at k = 1000 a float product is
        # already off by ~1e-4 rad); the features are then float.
        x = x.double()
        i = torch.arange(self.M // 2, dtype=torch.float64)
        # M/2 frequencies spaced evenly in log from 0.1 to the top one (the paper's: 1000).
        decades = 4.0 if self.obs_k_max == 1000 else math.log10(self.obs_k_max / 0.1)
        k = 0.1 * torch.pow(torch.tensor(10.0, dtype=torch.float64), decades * i / (self.M // 2 - 1))
        z = x.unsqueeze(-1) * k
        return torch.stack([torch.cos(z), torch.sin(z)], -1).flatten(-2).float()

    def forward(self, obs_ids, act_ids, state):  # state [B, N_S] -> action [B, N_A]
        B = state.shape[0]
        eo = self.obs_embedding(obs_ids).unsqueeze(1).expand(-1, B, -1)  # [N_S, B, D]
        ea = self.act_embedding(act_ids).unsqueeze(1).expand(-1, B, -1)  # [N_A, B, D]
        src = self.obs_norm(self.obs_proj(torch.cat([eo, self.phi(state.t())], -1)))
        tgt = self.act_norm(self.act_proj(ea))
        y = self.transformer(src, tgt)  # [N_A, B, d]
        return torch.tanh(self.head(torch.cat([ea, y], -1)).squeeze(-1).t())


def torch_actor_from(actor):
    md = actor.metadata
    if md.get("model", "anymorph") != "anymorph":
        sys.exit(f"this example builds AnyMorph; the file holds a {md['model']} actor")
    net = AnyMorphActor(*(int(md[k]) for k in ("V_obs", "V_act", "D", "M", "d", "heads", "ff",
                                               "layers")),
                        obs_k_max=float(md.get("obs_k_max", 1000)))
    # Weights by name, both ways: anymorph's dict -> torch, strict (every name, every shape).
    net.load_state_dict({k: torch.from_numpy(v.copy()) for k, v in actor.state_dict().items()})
    return net.eval()


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--actor", default=os.path.join(HERE, "..", "pretrained", "cheetahs",
                                                   "actor.safetensors"))
    p.add_argument("--morph", default="cheetah_7_full")
    p.add_argument("--tol", type=float, default=2e-5, help="max |difference| of the actions")
    args = p.parse_args()

    actor = anymorph.load_actor(args.actor)
    net = torch_actor_from(actor)

    # Real observations: a few steps of the actor itself on the body.
    env = anymorph.make(args.morph, seed=0, observation=actor.observation_layout)
    obs, _ = env.reset()
    batch = [obs]
    for _ in range(7):
        obs, *_ = env.step(actor.act(env, obs))
        batch.append(obs)
    states = np.stack(batch)  # [8, N_S] float32
    obs_ids = torch.from_numpy(env.obs_tokens.copy())
    act_ids = torch.from_numpy(env.act_tokens.copy())

    def compare(what):
        ours = actor.act(env, states)
        with torch.no_grad():
            theirs = net(obs_ids, act_ids, torch.from_numpy(states)).numpy()
        diff = float(np.abs(ours - theirs).max())
        ok = diff <= args.tol
        print(f"{what}: {states.shape[0]} observations of {args.morph}, max |anymorph - torch| "
              f"= {diff:.2e} ({'match' if ok else 'MISMATCH'}, tol {args.tol:g})")
        return ok

    before = actor.act(env, states)
    ok = compare("loaded weights")
    # The other way: change the weights in PyTorch (one small gradient step pushing every action
    # towards 0.5), hand them back to anymorph as a dict of arrays by name, compare again. A large
    # step saturates the actions and amplifies float rounding past the tolerance.
    opt = torch.optim.SGD(net.parameters(), lr=1e-4)
    loss = ((net(obs_ids, act_ids, torch.from_numpy(states)) - 0.5) ** 2).mean()
    loss.backward()
    opt.step()
    actor.load_state_dict({k: v.detach().numpy() for k, v in net.state_dict().items()})
    moved = float(np.abs(actor.act(env, states) - before).max())
    print(f"the step moved anymorph's actions by up to {moved:.3f}")
    ok = compare("after a torch SGD step") and moved > 1e-3 and ok
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
