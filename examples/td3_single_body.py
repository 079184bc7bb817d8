"""TD3 on one anymorph body through the Python env, CleanRL style (cleanrl/td3_continuous_action.py):
one file, read top to bottom: arguments, environment, networks, the loop.

    PYTHONPATH=build/python /usr/bin/python3 examples/td3_single_body.py --morph cheetah_7_full
    PYTHONPATH=build/python /usr/bin/python3 examples/td3_single_body.py --steps 300 --learning-starts 100

The networks are small MLPs over this one body's observation (not AnyMorph's token policy; for that
see anymorph.train). Time-outs are not terminal: the target bootstraps through `truncated` and
stops only at `terminated`. Speed on the 2-vCPU VM (2026-12-20, other jobs running): ~10k steps/s
in the random warm-up, ~13 steps/s once it learns, where Debian's python3-torch multiplies on the
reference BLAS (libopenblas0-pthread would take over); --hidden 64 --batch-size 64 is cheaper.
"""

import argparse
import copy
import time
from dataclasses import dataclass, fields

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

import anymorph


@dataclass
class Args:
    # --- run ---
    morph: str = "cheetah_7_full"  # benchmark name or MJCF path
    seed: int = 1  # environment, exploration and network seed
    steps: int = 100_000  # environment steps in all
    max_episode_steps: int = 1000  # time limit (truncation, not termination)
    threads: int = 1  # torch threads
    # --- TD3 ---
    buffer_size: int = 1_000_000  # replay capacity
    gamma: float = 0.99  # discount
    tau: float = 0.005  # Polyak factor of the target networks
    batch_size: int = 256  # minibatch size
    learning_rate: float = 3e-4  # Adam, actor and critics
    hidden: int = 256  # width of the two hidden layers
    policy_noise: float = 0.2  # target-policy smoothing noise (std, in action units)
    noise_clip: float = 0.5  # ... clipped to +-noise_clip
    exploration_noise: float = 0.1  # std of the noise on the actor's action
    learning_starts: int = 5_000  # initial steps of uniform random actions
    policy_frequency: int = 2  # critic updates per actor (and target) update


def parse_args():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    for f in fields(Args):
        p.add_argument("--" + f.name.replace("_", "-"), type=type(f.default), default=f.default)
    return Args(**vars(p.parse_args()))


class QNetwork(nn.Module):
    def __init__(self, obs_size, act_size, hidden):
        super().__init__()
        self.fc1 = nn.Linear(obs_size + act_size, hidden)
        self.fc2 = nn.Linear(hidden, hidden)
        self.fc3 = nn.Linear(hidden, 1)

    def forward(self, x, a):
        x = F.relu(self.fc1(torch.cat([x, a], 1)))
        return self.fc3(F.relu(self.fc2(x)))


class Actor(nn.Module):
    def __init__(self, obs_size, act_size, hidden, low, high):
        super().__init__()
        self.fc1 = nn.Linear(obs_size, hidden)
        self.fc2 = nn.Linear(hidden, hidden)
        self.fc_mu = nn.Linear(hidden, act_size)
        self.register_buffer("scale", torch.tensor((high - low) / 2, dtype=torch.float32))
        self.register_buffer("bias", torch.tensor((high + low) / 2, dtype=torch.float32))

    def forward(self, x):
        x = F.relu(self.fc2(F.relu(self.fc1(x))))
        return torch.tanh(self.fc_mu(x)) * self.scale + self.bias


class ReplayBuffer:
    """Transitions in preallocated float32 arrays; `done` is `terminated` only."""

    def __init__(self, capacity, obs_size, act_size, rng):
        self.obs = np.zeros((capacity, obs_size), np.float32)
        self.next_obs = np.zeros((capacity, obs_size), np.float32)
        self.act = np.zeros((capacity, act_size), np.float32)
        self.rew = np.zeros((capacity, 1), np.float32)
        self.done = np.zeros((capacity, 1), np.float32)
        self.capacity, self.n, self.i, self.rng = capacity, 0, 0, rng

    def add(self, obs, next_obs, act, rew, terminated):
        j = self.i
        self.obs[j], self.next_obs[j], self.act[j] = obs, next_obs, act
        self.rew[j], self.done[j] = rew, float(terminated)
        self.i, self.n = (j + 1) % self.capacity, min(self.n + 1, self.capacity)

    def sample(self, batch):
        idx = self.rng.integers(0, self.n, batch)
        return [torch.from_numpy(a[idx]) for a in (self.obs, self.act, self.next_obs, self.rew,
                                                   self.done)]


def main():
    args = parse_args()
    run_name = f"{args.morph}__td3_single_body__{args.seed}__{int(time.time())}"
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(args.seed)

    # --- environment ---
    env = anymorph.make(args.morph, max_episode_steps=args.max_episode_steps, seed=args.seed)
    obs_size, act_size = env.observation_space.shape[0], env.action_space.shape[0]
    low, high = env.action_space.low, env.action_space.high

    # --- networks ---
    actor = Actor(obs_size, act_size, args.hidden, low, high)
    qf1, qf2 = QNetwork(obs_size, act_size, args.hidden), QNetwork(obs_size, act_size, args.hidden)
    actor_target, qf1_target, qf2_target = copy.deepcopy(actor), copy.deepcopy(qf1), copy.deepcopy(qf2)
    q_optimizer = torch.optim.Adam(list(qf1.parameters()) + list(qf2.parameters()), lr=args.learning_rate)
    actor_optimizer = torch.optim.Adam(actor.parameters(), lr=args.learning_rate)
    rb = ReplayBuffer(min(args.buffer_size, args.steps), obs_size, act_size, rng)
    print(f"{run_name}: obs {obs_size}, act {act_size}, {args.steps} steps")

    # --- the loop ---
    start = time.time()
    obs, _ = env.reset(seed=args.seed)
    episode_return, episode_length, returns = 0.0, 0, []
    qf_loss = actor_loss = torch.tensor(0.0)
    for global_step in range(args.steps):
        # Act: uniform random warm-up, then the actor plus Gaussian exploration noise.
        if global_step < args.learning_starts:
            action = env.action_space.sample()
        else:
            with torch.no_grad():
                action = actor(torch.from_numpy(obs).unsqueeze(0))[0].numpy()
            action += rng.normal(0, args.exploration_noise * actor.scale.numpy())
            action = np.clip(action, low, high).astype(np.float32)

        next_obs, reward, terminated, truncated, info = env.step(action)
        # A time-out is not terminal: store the real next observation, done = terminated.
        rb.add(obs, next_obs, action, reward, terminated)
        episode_return += reward
        episode_length += 1
        obs = next_obs
        if terminated or truncated:
            returns.append(episode_return)
            print(f"global_step={global_step + 1}, episodic_return={episode_return:.1f}, "
                  f"length={episode_length}, {info['reason']}")
            obs, _ = env.reset()
            episode_return, episode_length = 0.0, 0

        # Learn.
        if global_step >= args.learning_starts:
            s, a, s2, r, done = rb.sample(args.batch_size)
            with torch.no_grad():
                # Target-policy smoothing: clipped noise on the target actor's action.
                noise = (torch.randn_like(a) * args.policy_noise * actor.scale).clamp(
                    -args.noise_clip * actor.scale, args.noise_clip * actor.scale)
                a2 = (actor_target(s2) + noise).clamp(actor.bias - actor.scale,
                                                      actor.bias + actor.scale)
                # Clipped double Q: the min of the twin target critics.
                q_next = torch.min(qf1_target(s2, a2), qf2_target(s2, a2))
                y = r + (1 - done) * args.gamma * q_next
            qf_loss = F.mse_loss(qf1(s, a), y) + F.mse_loss(qf2(s, a), y)
            q_optimizer.zero_grad()
            qf_loss.backward()
            q_optimizer.step()

            # Delayed actor update and Polyak averaging of all three targets.
            if global_step % args.policy_frequency == 0:
                actor_loss = -qf1(s, actor(s)).mean()
                actor_optimizer.zero_grad()
                actor_loss.backward()
                actor_optimizer.step()
                for net, target in ((actor, actor_target), (qf1, qf1_target), (qf2, qf2_target)):
                    for p, tp in zip(net.parameters(), target.parameters()):
                        tp.data.mul_(1 - args.tau).add_(args.tau * p.data)

        if (global_step + 1) % 1000 == 0:
            sps = int((global_step + 1) / (time.time() - start))
            print(f"step {global_step + 1}: losses/qf_loss={qf_loss.item():.3f} "
                  f"losses/actor_loss={actor_loss.item():.3f} charts/SPS={sps}")
    env.close()
    last = f"{np.mean(returns[-5:]):.1f}" if returns else "none finished"
    print(f"done: {args.steps} steps in {time.time() - start:.1f} s, "
          f"mean return of the last episodes: {last}")


if __name__ == "__main__":
    main()
