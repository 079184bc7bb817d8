#!/usr/bin/env python3
"""How far into tanh's saturation an actor's output sits, along one deterministic episode.

The actor's last linear layer is scaled by 1/8, so its output is tanh(x / 8) and the
pre-activation x = 8 atanh(output) can be read back for |x| up to about 60. The episode itself
is driven by the unscaled actions tanh(x).

  PYTHONPATH=build/python python3 preactivations.py ACTOR.safetensors BODY [BODY ...]
"""
import sys

import numpy as np

import anymorph

LAST_LAYER = ("down.action_base.l3", "head", "decoder")  # SMP, AnyMorph, Amorpheus
SCALE = 8.0


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    actor = anymorph.load_actor(sys.argv[1])
    weights = {k: np.array(v) for k, v in actor.state_dict().items()}
    last = [p for p in LAST_LAYER if p + ".weight" in weights]
    if not last:
        sys.exit(f"{sys.argv[1]}: no output layer named {' or '.join(LAST_LAYER)}")
    for suffix in (".weight", ".bias"):
        weights[last[0] + suffix] /= SCALE
    actor.load_state_dict(weights)
    print("body | steps | median abs(x) | abs(x) < 8 | 8 <= abs(x) < 9.01 | abs(x) >= 9.01")
    for body in sys.argv[2:]:
        env = anymorph.make(body, observation=actor.observation_layout, seed=0)
        obs, _ = env.reset(seed=0)
        xs = []
        for step in range(1000):
            y = np.asarray(actor.act(body, obs[None, :].astype(np.float32)))[0].astype(np.float64)
            x = SCALE * np.arctanh(np.clip(y, -1 + 1e-7, 1 - 1e-7))
            xs.append(x)
            obs, _, terminated, truncated, _ = env.step(np.tanh(x).astype(np.float32))
            if terminated or truncated:
                break
        ax = np.abs(np.concatenate(xs))
        print(f"{body} | {step + 1} | {np.median(ax):.2f} | {np.mean(ax < 8):.3f} | "
              f"{np.mean((ax >= 8) & (ax < 9.01)):.3f} | {np.mean(ax >= 9.01):.3f}")


if __name__ == "__main__":
    main()
