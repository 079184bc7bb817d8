"""Environments with Gymnasium's method names and return tuples, over anymorph's C++ core.

Env: one body. reset(seed=) -> (obs, info); step(action) -> (obs, reward, terminated, truncated,
info). terminated is a terminal state (the body fell, or its physics went non-finite); truncated
is the time limit, not terminal for TD3. info["reason"] says why an episode ended.

VectorEnv: many bodies (any mix) stepped together in C++ with the GIL released. Observations are
a list, one float32 array per body (the sizes differ), all views into one buffer written by the
step. Like Gymnasium's vector envs (0.26-0.29) it auto-resets: an ended body starts its next
episode at once, its returned observation is that episode's first, and info holds
"final_observation" and "final_info" (object arrays, None where the body goes on) with the masks
"_final_observation" and "_final_info".
"""

import os

import numpy as np

from . import _core
from .spaces import Box


def _entropy_seed():
    return int.from_bytes(os.urandom(8), "little") >> 1


def _check_seed(seed, who):
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"{who}: seed must be a non-negative int, got {seed!r}")
    return int(seed) % 2**64


class Env:
    """One anymorph body as a Gymnasium-style environment (use anymorph.make)."""

    def __init__(self, morph, physics="bullet", max_episode_steps=1000, seed=None,
                 render_mode=None, width=640, height=420, observation="benchmark"):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: anymorph renders 'rgb_array' only")
        self._core = _core.CoreEnv(morph, physics, max_episode_steps, observation)
        self._seed = _check_seed(seed, "make") if seed is not None else _entropy_seed()
        self._episode = 0
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        self.metadata = {"render_modes": ["rgb_array"], "render_fps": round(1 / self._core.dt)}
        self.observation_space = Box(-np.inf, np.inf, (self._core.obs_size,), np.float32)
        self.action_space = Box(np.asarray(self._core.ctrl_low), np.asarray(self._core.ctrl_high),
                                (self._core.act_size,), np.float32, seed=seed)
        self.spec = None

    # --- the Gymnasium API ---
    def reset(self, *, seed=None, options=None):
        """Starts an episode. A seed restarts the stream: episode k after reset(seed=s) is
        seeded s + k, as `anymorph sim run --seed s` seeds them."""
        seed = _check_seed(seed, f"reset on '{self.name}'")
        if seed is not None:
            self._seed, self._episode = seed, 0
        episode_seed = (self._seed + self._episode) % 2**64
        self._episode += 1
        obs = self._core.reset(episode_seed)
        return obs, {"episode_seed": episode_seed}

    def step(self, action):
        obs, reward, terminated, truncated, reason, nonfinite = self._core.step(action)
        info = {"reason": reason}
        if nonfinite:
            info["nonfinite"] = True
        return obs, reward, terminated, truncated, info

    def render(self):
        """The body as simulated now, side view: (height, width, 3) uint8 RGB."""
        return self._core.render(self.width, self.height)

    def close(self):
        """Frees the physics world; the env cannot step afterwards."""
        self._core.close()

    @property
    def unwrapped(self):
        return self

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    # --- what the body is ---
    @property
    def name(self):
        return self._core.name

    @property
    def morphology(self):
        """The anymorph.Morphology (bodies, masses, joints, motors, tokens)."""
        return self._core.morphology

    @property
    def physics(self):
        return self._core.physics

    @property
    def observation_layout(self):
        """The observation layout: "benchmark", or "restricted" (each joint's raw angle and
        velocity in values 17-18 of its body, 0 in value 19)."""
        return self._core.observation_layout

    @property
    def obs_tokens(self):
        """One token id per observation value (19 per body), int64."""
        return self._core.obs_tokens

    @property
    def act_tokens(self):
        """One token id per action value, in action order, int64."""
        return self._core.act_tokens

    @property
    def bodies(self):
        return self.morphology.bodies

    @property
    def parents(self):
        """Parent of each body (pre-order, the observation order), -1 for the root."""
        return self.morphology.parents

    @property
    def motor_bodies(self):
        """The body each action value drives."""
        return self.morphology.motor_bodies

    @property
    def motor_names(self):
        return tuple(self._core.motor_names)

    @property
    def dt(self):
        """Seconds of simulated time per step."""
        return self._core.dt

    @property
    def max_episode_steps(self):
        return self._core.max_episode_steps

    @property
    def elapsed_steps(self):
        return self._core.elapsed_steps

    def __repr__(self):
        return (f"<anymorph.Env {self.name} ({self.physics}): obs {self.observation_space.shape}, "
                f"act {self.action_space.shape}>")


class VectorEnv:
    """Many bodies stepped together, auto-resetting (use anymorph.make_vec)."""

    def __init__(self, morphs, physics="bullet", max_episode_steps=1000, seed=None, threads=2,
                 observation="benchmark"):
        morphs = list(morphs)
        self._core = _core.CoreVecEnv(morphs, physics, max_episode_steps, threads, observation)
        self.num_envs = self._core.num_envs
        self._seed = _check_seed(seed, "make_vec") if seed is not None else _entropy_seed()
        self._started = False
        self.morphologies = [self._core.morphology(i) for i in range(self.num_envs)]
        self.names = [m.name for m in self.morphologies]
        self.observation_spaces = [
            Box(-np.inf, np.inf, (self._core.obs_size(i),), np.float32)
            for i in range(self.num_envs)]
        self.action_spaces = []
        for i in range(self.num_envs):
            lo, hi = self._core.ctrl_range(i)
            self.action_spaces.append(Box(np.asarray(lo), np.asarray(hi), (len(lo),), np.float32,
                                          seed=None if seed is None else seed + i))
        self.max_episode_steps = max_episode_steps

    def reset(self, *, seed=None, options=None):
        """Starts an episode in every body. A seed (or, at the first reset, make_vec's) restarts
        the seed streams: body i's episode k is seeded from (seed, i, k) as sim::VecEnv does."""
        seed = _check_seed(seed, "vector env reset")
        if seed is None and not self._started:
            seed = self._seed
        if seed is not None:
            self._seed = seed
        self._started = True
        return self._core.reset(seed), {}

    def step(self, actions):
        """actions: one array per body. Returns (obs list, rewards (N,), terminated (N,),
        truncated (N,), info)."""
        obs, rew, term, trunc, ended, final_obs, final_info = self._core.step(actions)
        info = {}
        if ended:
            mask = term | trunc
            fo = np.empty(self.num_envs, dtype=object)
            fi = np.empty(self.num_envs, dtype=object)
            for i in range(self.num_envs):
                fo[i], fi[i] = final_obs[i], final_info[i]
            info = {"final_observation": fo, "_final_observation": mask,
                    "final_info": fi, "_final_info": mask.copy()}
        return obs, rew, term, trunc, info

    def sample_actions(self):
        """One random action per body (each action space's sample())."""
        return [space.sample() for space in self.action_spaces]

    def episode_seed(self, i, k):
        """The reset seed of body i's episode k under the current seed."""
        return _core.CoreVecEnv.episode_seed(self._seed, i, k)

    def obs_tokens(self, i):
        return self._core.obs_tokens(i)

    def act_tokens(self, i):
        return self._core.act_tokens(i)

    def close(self):
        """Frees every body's physics world; the vector env cannot step afterwards."""
        self._core.close()

    @property
    def unwrapped(self):
        return self

    def __len__(self):
        return self.num_envs

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    @property
    def observation_layout(self):
        """The observation layout of every body: "benchmark" or "restricted"."""
        return self._core.observation_layout

    def __repr__(self):
        return f"<anymorph.VectorEnv {self.num_envs} bodies: {', '.join(self.names)}>"


def make(name_or_mjcf_path, physics="bullet", max_episode_steps=1000, seed=None,
         render_mode=None, width=640, height=420, observation="benchmark"):
    """One environment: a benchmark name, an MJCF path, or an anymorph.Morphology.
    seed=None draws one from the OS (as Gymnasium does); reset(seed=...) overrides it.
    observation: "benchmark" or "restricted"; an actor needs the layout it was trained on
    (actor.observation_layout)."""
    return Env(name_or_mjcf_path, physics, max_episode_steps, seed, render_mode, width, height,
               observation)


def make_vec(morphs=None, *, task=None, split="train", physics="bullet", max_episode_steps=1000,
             seed=None, threads=2, observation="benchmark"):
    """A vector env over a list of bodies (names, MJCF paths, Morphology objects), or over one
    split of a benchmark task: make_vec(task="cheetahs", split="train")."""
    if morphs is None:
        if task is None:
            raise ValueError("make_vec needs a list of bodies or task= (see anymorph.tasks())")
        morphs = _core.morphologies(task, split)
        if not morphs:
            raise ValueError(f"task {task!r} has no {split!r} bodies")
    elif task is not None:
        raise ValueError("make_vec: give a list of bodies or task=, not both")
    elif isinstance(morphs, (str, os.PathLike)):
        morphs = [morphs]
    return VectorEnv(morphs, physics, max_episode_steps, seed, threads, observation)
