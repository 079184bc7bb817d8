"""anymorph.make: Gymnasium's tuples and dtypes, terminated vs truncated, seeds against the C++
environment and the CLI, errors that name the body, rendering, tokens and the body tree."""

import re

import numpy as np
import pytest

import anymorph
from conftest import cli


def run_zero_episode(env, seed=None):
    """Zero actions until the episode ends: (return, length, terminated, truncated, reason)."""
    env.reset(seed=seed)
    a = np.zeros(env.action_space.shape, np.float32)
    ret, n = 0.0, 0
    while True:
        _, r, term, trunc, info = env.step(a)
        ret += r
        n += 1
        if term or trunc:
            return ret, n, term, trunc, info["reason"]


def test_spaces_and_tuples_have_gymnasium_shapes_and_dtypes():
    env = anymorph.make("cheetah_7_full", seed=0)
    assert env.observation_space.shape == (133,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (6,) and env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    obs, info = env.reset(seed=0)
    assert isinstance(obs, np.ndarray) and obs.dtype == np.float32 and obs.shape == (133,)
    assert isinstance(info, dict)
    assert env.observation_space.contains(obs)
    a = env.action_space.sample()
    assert a.dtype == np.float32 and env.action_space.contains(a)
    out = env.step(a)
    assert len(out) == 5
    obs, reward, terminated, truncated, info = out
    assert obs.dtype == np.float32 and obs.shape == (133,)
    assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
    assert info["reason"] == "" and not terminated and not truncated


def test_box_contains_and_sample():
    box = anymorph.Box(-1.0, 1.0, (3,), np.float32, seed=1)
    assert box.contains(np.zeros(3, np.float32))
    assert not box.contains(np.zeros(4, np.float32))
    assert not box.contains(np.full(3, 2, np.float32))
    assert not box.contains(np.zeros(3, np.float64))  # float64 does not cast safely to float32
    assert np.array_equal(anymorph.Box(-1, 1, (3,), seed=1).sample(), box.sample())
    unbounded = anymorph.Box(-np.inf, np.inf, (5,))
    assert unbounded.sample().shape == (5,) and not unbounded.is_bounded()


def test_time_limit_truncates_and_does_not_terminate():
    env = anymorph.make("cheetah_7_full", max_episode_steps=40, seed=0)
    ret, n, term, trunc, reason = run_zero_episode(env)
    assert (n, term, trunc, reason) == (40, False, True, "time limit")
    # The benchmark's own limit, 1000 steps: the resting cheetah is truncated, not terminated.
    env = anymorph.make("cheetah_7_full", seed=0)
    _, n, term, trunc, reason = run_zero_episode(env)
    assert (n, term, trunc, reason) == (1000, False, True, "time limit")


def test_a_fall_terminates_with_its_reason():
    env = anymorph.make("walker_7_main", seed=0)
    _, n, term, trunc, reason = run_zero_episode(env)
    assert term and not trunc and n < 1000
    assert reason and reason != "time limit"


def test_same_seed_same_observations_other_seed_others():
    def rollout(seed):
        env = anymorph.make("humanoid_2d_9_full")
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        traj = [obs]
        for _ in range(30):
            obs, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            traj.append(obs)
        return np.stack(traj)

    assert np.array_equal(rollout(7), rollout(7))
    assert not np.array_equal(rollout(7)[0], rollout(8)[0])


def test_episode_seeds_follow_the_cli():
    """reset(seed=s) then reset(): episodes seeded s, s+1, ... as `anymorph sim run --seed s`
    seeds them; returns, lengths and reasons equal the CLI's, which steps the C++ Env itself."""
    out = cli("sim", "run", "--morph", "walker_7_main", "--steps", 600, "--policy", "zero",
              "--seed", 11)
    episodes = re.findall(r"episode (\d+): return (-?[\d.]+), length (\d+), (\w+): (.*)", out)
    assert len(episodes) >= 2
    env = anymorph.make("walker_7_main")
    for k, (_, ret, length, how, reason) in enumerate(episodes):
        got = run_zero_episode(env, seed=11 if k == 0 else None)
        assert abs(got[0] - float(ret)) < 1e-3
        assert got[1] == int(length)
        assert (got[2], got[3]) == (how == "terminated", how == "truncated")
        assert got[4] == reason.strip()
    _, info = env.reset()
    assert info["episode_seed"] == 11 + len(episodes)


def test_reset_stream_equals_an_explicit_seed():
    a, b = anymorph.make("hopper_5", seed=3), anymorph.make("hopper_5")
    a.reset()
    obs_a, info = a.reset()
    assert info["episode_seed"] == 4
    obs_b, _ = b.reset(seed=4)
    assert np.array_equal(obs_a, obs_b)


def test_step_errors_name_the_body_and_the_sizes():
    env = anymorph.make("cheetah_7_full", seed=0)
    with pytest.raises(RuntimeError, match="cheetah_7_full.*before reset"):
        env.step(np.zeros(6, np.float32))
    env.reset()
    with pytest.raises(ValueError, match=r"cheetah_7_full.*\(5,\).*\(6,\)"):
        env.step(np.zeros(5, np.float32))
    with pytest.raises(ValueError, match=r"cheetah_7_full.*\(1, 6\).*\(6,\)"):
        env.step(np.zeros((1, 6), np.float32))
    with pytest.raises(ValueError, match="cheetah_7_full.*not finite"):
        env.step(np.array([0, 0, np.nan, 0, 0, 0], np.float32))
    env.step(np.zeros(6))  # float64 and lists are fine; the bad calls changed nothing
    short = anymorph.make("cheetah_7_full", max_episode_steps=2, seed=0)
    short.reset()
    short.step([0] * 6)
    assert short.step([0] * 6)[3]
    with pytest.raises(RuntimeError, match="cheetah_7_full.*after its episode ended.*time limit"):
        short.step([0] * 6)
    short.reset()
    short.step([0] * 6)  # reset() makes it steppable again


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="max_episode_steps"):
        anymorph.make("cheetah_7_full", max_episode_steps=0)
    with pytest.raises(ValueError, match="max_episode_steps"):
        anymorph.make("cheetah_7_full", max_episode_steps=1001)
    with pytest.raises(ValueError, match="physics"):
        anymorph.make("cheetah_7_full", physics="havok")
    with pytest.raises(ValueError, match="render_mode"):
        anymorph.make("cheetah_7_full", render_mode="human")
    with pytest.raises(anymorph.MorphologyError, match="cheetah_99"):
        anymorph.make("cheetah_99")


def test_physics_argument_passes_through():
    assert "bullet" in anymorph.physics_choices()
    assert anymorph.make("hopper_5", physics="bullet").physics == "bullet"
    for name in anymorph.physics_choices():
        env = anymorph.make("hopper_5", physics=name, seed=0)
        assert env.physics == name
        obs, _ = env.reset()
        obs, *_ = env.step(np.zeros(env.action_space.shape, np.float32))
        assert obs.shape == env.observation_space.shape
    if "mujoco" not in anymorph.physics_choices():
        with pytest.raises(RuntimeError, match="mujoco"):
            anymorph.make("hopper_5", physics="mujoco")


def test_restricted_observation_gives_joint_velocities():
    bench = anymorph.make("cheetah_3_back", seed=4)
    restricted = anymorph.make("cheetah_3_back", seed=4, observation="restricted")
    assert (bench.observation_layout, restricted.observation_layout) == ("benchmark", "restricted")
    a = np.full(bench.action_space.shape, 0.5, np.float32)
    last = {}
    for env in (bench, restricted):
        env.reset()
        for _ in range(3):
            obs, *_ = env.step(a)
        last[env.observation_layout] = obs.reshape(-1, 19)
    b, r = last["benchmark"], last["restricted"]
    # Values 1-16 of every body agree; 17-19 are the angle, the joint's velocity and 0.
    assert np.array_equal(b[:, :16], r[:, :16])
    assert np.all(r[:, 18] == 0)
    assert np.abs(r[:, 17]).max() > 0.1
    assert np.all(b[1:, 17] > 0)  # the benchmark's joint range, constant
    vec = anymorph.make_vec(["cheetah_3_back", "hopper_3"], observation="restricted", seed=0)
    assert vec.observation_layout == "restricted"
    with pytest.raises(ValueError, match="benchmark or restricted"):
        anymorph.make("cheetah_3_back", observation="full")


@pytest.mark.skipif("mujoco" not in anymorph.physics_choices(), reason="built without MuJoCo")
def test_mujoco_episodes_equal_the_cli():
    out = cli("sim", "run", "--morph", "walker_7_main", "--steps", 600, "--policy", "zero",
              "--seed", 11, "--physics", "mujoco")
    episodes = re.findall(r"episode (\d+): return (-?[\d.]+), length (\d+), (\w+): (.*)", out)
    assert episodes
    env = anymorph.make("walker_7_main", physics="mujoco")
    for k, (_, ret, length, how, reason) in enumerate(episodes):
        got = run_zero_episode(env, seed=11 if k == 0 else None)
        assert abs(got[0] - float(ret)) < 1e-3 and got[1] == int(length)
        assert got[4] == reason.strip()
    bullet = run_zero_episode(anymorph.make("walker_7_main"), seed=11)
    assert bullet[0] != pytest.approx(float(episodes[0][1]), abs=1e-3)  # another engine


def test_tokens_and_body_tree():
    env = anymorph.make("walker_7_main", seed=0)
    m = env.morphology
    assert env.obs_tokens.dtype == np.int64 and env.obs_tokens.shape == (19 * len(m.bodies),)
    assert env.act_tokens.shape == env.action_space.shape
    assert not env.obs_tokens.flags.writeable
    assert np.array_equal(env.obs_tokens, m.obs_tokens)
    assert np.array_equal(env.act_tokens, m.act_tokens)
    assert env.parents[0] == -1 and all(0 <= p < i for i, p in enumerate(env.parents) if i)
    assert len(env.motor_bodies) == env.action_space.shape[0]
    assert len(set(env.obs_tokens)) == len(env.obs_tokens)


def test_own_mjcf_file(tmp_path):
    path = anymorph.generate("cheetah_7_full", prune="bfoot", name="no_bfoot", out=tmp_path)
    env = anymorph.make(path, seed=0)
    assert env.name == "no_bfoot"
    assert env.observation_space.shape == (19 * 6,) and env.action_space.shape == (5,)
    obs, _ = env.reset()
    obs, *_ = env.step(env.action_space.sample())
    assert np.all(np.isfinite(obs))
    # MJCF text straight in, no file.
    env2 = anymorph.make(anymorph.parse_mjcf(open(path).read()), seed=0)
    assert np.array_equal(env2.reset()[0], anymorph.make(path, seed=0).reset()[0])


def test_render_rgb_array_and_close():
    env = anymorph.make("cheetah_7_full", seed=0, render_mode="rgb_array", width=320, height=200)
    env.reset()
    img = env.render()
    assert img.shape == (200, 320, 3) and img.dtype == np.uint8
    assert img.min() < 100 and img.max() == 255  # a robot drawn on a light background
    assert np.array_equal(img, env.render())
    for _ in range(20):
        env.step(env.action_space.sample())
    assert not np.array_equal(img, env.render())
    env.close()
    with pytest.raises(RuntimeError, match="cheetah_7_full.*closed"):
        env.step(np.zeros(6))
