"""anymorph: agent-agnostic RL (AnyMorph, ICML 2022) from Python.

    import anymorph
    env = anymorph.make("cheetah_7_full")                 # or an MJCF path
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    actor = anymorph.load_actor("pretrained/cheetahs/actor.safetensors")
    action = actor.act(env, obs)

Environments (make, make_vec), morphologies (morphologies, morphology, generate, random, lengths),
policies (load_actor) and training (train, evaluate, reproduce); python/README.md says where to read on.
"""

from . import _core
from ._core import (Actor, Morphology, MorphologyError, load_actor, max_threads, morphologies,
                    morphology, parse_mjcf, physics_choices, set_threads, tasks, templates,
                    train_flags)
from .envs import Env, VectorEnv, make, make_vec
from .spaces import Box
from .training import evaluate, reproduce, train
from .variants import generate, lengths, random

__all__ = [
    "Actor", "Box", "Env", "Morphology", "MorphologyError", "VectorEnv", "evaluate", "generate",
    "lengths", "load_actor", "make", "make_vec", "max_threads", "morphologies", "morphology",
    "parse_mjcf", "physics_choices", "random", "reproduce", "set_threads", "tasks", "templates",
    "train", "train_flags",
]
