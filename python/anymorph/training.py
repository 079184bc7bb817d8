"""Training, evaluation and the reproduction check from Python: the C++ code that
`anymorph train`, `anymorph eval` and `anymorph reproduce` run, with Td3Config's fields as
keyword arguments, results as dicts."""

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


def reproduce(run, *, steps=None, out=None, against=None):
    """Checks that this build gives a run's numbers, as `anymorph reproduce` does.

    Trains the run's config.toml again for its first steps (steps=, by default the log's rows in
    the first 8,000 steps and its first row at least) into out= (a new directory; by default a
    temporary one), or takes against=, a rerun made already by any build, and compares the two
    log.csv files row for row, timings aside. Returns {"reproduced", "rows_compared",
    "last_step"}, and where the logs differ, the first place: "departs_at" (1-based row), "step",
    "column", "run_value", "rerun_value".
    """
    if against is not None and (steps is not None or out is not None):
        raise ValueError("reproduce(): against= compares a rerun made already; drop steps= and out=")
    return _core._reproduce(os.fspath(run), int(steps or 0),
                            os.fspath(out) if out is not None else "",
                            os.fspath(against) if against is not None else "")
