"""Training and evaluation from Python: the C++ trainer and evaluator that `anymorph train` and
`anymorph eval` run, with Td3Config's fields as keyword arguments, results as dicts."""

import os

from . import _core


def train(out, *, resume=False, quiet=True, max_minutes=0.0, config=None, **flags):
    """Trains a policy with TD3 into the run directory `out`, as `anymorph train` does.

    flags: the CLI's train flags with underscores, the Td3Config fields
    (anymorph.train_flags() lists them with defaults): task, morphs, model, preset, steps, seed,
    threads, batch_size, lr, ... An unknown flag is a TypeError listing the valid ones.
    config: a key = value file (a run's config.toml) read first; flags override it.
    resume: continue `out` from its last checkpoint (steps= may raise the budget).
    Ctrl-C stops the run at its next checkpoint. Returns {"out", "env_steps", "updates",
    "rounds", "last_returns" {body: return}, "config" {flag: value}, "log" {column: [values]}}.
    """
    return _core._train(os.fspath(out), flags, resume, quiet, float(max_minutes),
                        os.fspath(config) if config is not None else "")


def evaluate(run=None, *, split="test", task=None, morphs=None, policy="actor", episodes=10,
             seed=1_000_003, threads=2, max_episode_steps=1000, physics=None):
    """Deterministic evaluation, as `anymorph eval` runs it.

    run: a run directory, an actor .safetensors file, or an anymorph.Actor (None for the random
    and zero policies). The bodies: morphs=[names or paths], else task= and split=, else the
    run's own task and split ("train" or "test", held out). policy: actor, random, zero, or all
    (a dict of the three). physics: the run's own by default (else bullet); another one is a
    cross-physics zero-shot test. Returns {"split", "policy", "physics", "morphs": {body:
    {"mean", "ci95", "n", "returns", "lengths"}}, "overall": mean over bodies, "episodes": every
    episode pooled}.
    """
    if run is not None and isinstance(run, os.PathLike):
        run = os.fspath(run)
    if isinstance(morphs, str):
        morphs = morphs.split(",")
    morphs = [os.fspath(m) for m in morphs] if morphs else []
    return _core._evaluate(run, task or "", split, morphs, policy, episodes, seed, threads,
                           max_episode_steps, physics or "")
