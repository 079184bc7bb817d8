"""What the Python layer costs: environment steps per second through anymorph's Python API
against the same stepping done entirely in C++, on the same machine in the same run.

    PYTHONPATH=build/python /usr/bin/python3 bench/python_env.py [--steps 3000] [--reps 5]

  single: one body, a fixed action, env.step from a Python loop, against sim::Env stepped by
          C++ (CppVecEnv.run over that one body, one thread).
  vector: a task's training bodies, make_vec(threads=T).step from a Python loop (actions as a
          list of float32 arrays, a list of observations back, info built), against
          sim::VecEnv.step looped in C++ (CppVecEnv.run) with the same bodies and threads.
Steps per second count one step of one body. Each figure is the median of --reps runs,
the two sides interleaved so that load from other jobs falls on both.
"""

import argparse
import json
import statistics
import time

import numpy as np

import anymorph


def rate(f, steps):
    t = time.perf_counter()
    f()
    return steps / (time.perf_counter() - t)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--morph", default="cheetah_7_full")
    p.add_argument("--task", default="cheetahs")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--steps", type=int, default=3000, help="steps per body per run")
    p.add_argument("--reps", type=int, default=5)
    args = p.parse_args()
    n = args.steps
    out = {}

    # --- one body ---
    env = anymorph.make(args.morph, seed=0)
    a = np.full(env.action_space.shape, 0.3, np.float32)
    cpp1 = anymorph._core.CppVecEnv([args.morph], 1, 0)
    a1 = [a.astype(np.float64).tolist()]

    def py_single():
        env.reset(seed=0)
        for _ in range(n):
            if env.step(a)[3]:  # the cheetah never falls; a truncation resets
                env.reset()

    py, cpp = [], []
    for _ in range(args.reps):
        py.append(rate(py_single, n))
        cpp.append(rate(lambda: cpp1.run(a1, n), n))
    out["single"] = {"morph": args.morph, "python_steps_per_s": statistics.median(py),
                     "cpp_steps_per_s": statistics.median(cpp)}

    # --- a vector env over the task's training bodies ---
    names = anymorph.morphologies(args.task, "train")
    vec = anymorph.make_vec(names, seed=0, threads=args.threads)
    acts = [np.full(s.shape, 0.3, np.float32) for s in vec.action_spaces]
    cppv = anymorph._core.CppVecEnv(names, args.threads, 0)
    actsd = [x.astype(np.float64).tolist() for x in acts]
    vec.reset()

    def py_vec():
        for _ in range(n):
            vec.step(acts)

    py, cpp = [], []
    for _ in range(args.reps):
        py.append(rate(py_vec, n * len(names)))
        cpp.append(rate(lambda: cppv.run(actsd, n), n * len(names)))
    out["vector"] = {"task": args.task, "bodies": len(names), "threads": args.threads,
                     "python_steps_per_s": statistics.median(py),
                     "cpp_steps_per_s": statistics.median(cpp)}
    for k, v in out.items():
        v["python_over_cpp"] = v["python_steps_per_s"] / v["cpp_steps_per_s"]
        print(f"{k:7s} python {v['python_steps_per_s']:9.0f} steps/s   C++ "
              f"{v['cpp_steps_per_s']:9.0f} steps/s   ratio {v['python_over_cpp']:.2f}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
