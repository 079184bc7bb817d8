"""anymorph.make_vec: many bodies at once, Gymnasium's auto-reset (final_observation,
final_info), terminated vs truncated per body, the C++ VecEnv's trajectories, one observation
buffer per step, and errors that leave every body as it was."""

import numpy as np
import pytest

import anymorph

BODIES = ["cheetah_7_full", "walker_7_main", "hopper_5"]


def random_actions(vec, rng):
    return [rng.uniform(-1, 1, s.shape).astype(np.float32) for s in vec.action_spaces]


def test_task_split_and_shapes():
    vec = anymorph.make_vec(task="cheetahs", split="train", seed=0)
    names = anymorph.morphologies("cheetahs", "train")
    assert vec.names == names and vec.num_envs == len(names)
    obs, info = vec.reset()
    assert isinstance(obs, list) and len(obs) == len(names)
    for o, m, space in zip(obs, vec.morphologies, vec.observation_spaces):
        assert o.dtype == np.float32 and o.shape == (19 * len(m.bodies),) == space.shape
    obs, rew, term, trunc, info = vec.step(vec.sample_actions())
    assert rew.dtype == np.float64 and rew.shape == (len(names),)
    assert term.dtype == np.bool_ and trunc.dtype == np.bool_ and term.shape == (len(names),)


def test_observations_are_views_of_one_buffer_per_step():
    vec = anymorph.make_vec(BODIES, seed=0)
    obs, _ = vec.reset()
    base = obs[0].base
    assert base is not None and all(o.base is base for o in obs)
    assert base.size == sum(o.size for o in obs)
    nxt, *_ = vec.step(vec.sample_actions())
    assert nxt[0].base is not base  # a new buffer: the previous step's arrays stay as they were
    assert not np.shares_memory(obs[0], nxt[0])


def test_auto_reset_gives_final_observation_and_the_next_episode():
    limit = 15
    vec = anymorph.make_vec(BODIES, max_episode_steps=limit, seed=5)
    singles = [anymorph.make(b, max_episode_steps=limit) for b in BODIES]
    obs, _ = vec.reset()
    for i, env in enumerate(singles):
        o, _ = env.reset(seed=vec.episode_seed(i, 0))
        assert np.array_equal(o, obs[i])
    rng = np.random.default_rng(1)
    returns = np.zeros(len(BODIES))
    for t in range(limit):
        acts = random_actions(vec, rng)
        obs, rew, term, trunc, info = vec.step(acts)
        returns += rew
        ref = [env.step(a) for env, a in zip(singles, acts)]
        if t < limit - 1:
            assert "final_observation" not in info
            for i, r in enumerate(ref):
                assert np.array_equal(obs[i], r[0]) and rew[i] == r[1]
    # Every body hit the time limit on the same step: truncated, not terminated.
    assert trunc.all() and not term.any()
    assert info["_final_observation"].all() and info["_final_info"].all()
    for i, (env, r) in enumerate(zip(singles, ref)):
        assert np.array_equal(info["final_observation"][i], r[0])
        assert info["final_info"][i]["reason"] == "time limit"
        assert info["final_info"][i]["episode"]["l"] == limit
        assert info["final_info"][i]["episode"]["r"] == pytest.approx(returns[i])
        # The returned observation is the next episode's first.
        first, _ = env.reset(seed=vec.episode_seed(i, 1))
        assert np.array_equal(obs[i], first)


def test_a_terminated_body_resets_alone():
    vec = anymorph.make_vec(["walker_7_main", "cheetah_7_full"], seed=0)
    vec.reset()
    zeros = [np.zeros(s.shape, np.float32) for s in vec.action_spaces]
    for _ in range(1000):
        obs, rew, term, trunc, info = vec.step(zeros)
        if term[0]:
            break
    assert term[0] and not trunc[0] and not term[1] and not trunc[1]
    assert list(info["_final_observation"]) == [True, False]
    assert info["final_observation"][1] is None and info["final_info"][1] is None
    assert info["final_info"][0]["reason"] not in ("", "time limit")
    assert vec._core.episodes(0) == 2 and vec._core.episodes(1) == 1


def test_trajectories_equal_the_cpp_vec_env():
    """The Python vector env against sim::VecEnv bound as it is, with resets on the way."""
    seed, steps = 9, 300
    vec = anymorph.make_vec(BODIES, seed=seed)
    cpp = anymorph._core.CppVecEnv(BODIES, 2, seed)
    obs, _ = vec.reset()
    rng = np.random.default_rng(2)
    resets = 0
    for _ in range(steps):
        for i in range(len(BODIES)):
            assert np.array_equal(obs[i], cpp.obs(i))
        acts = random_actions(vec, rng)
        obs, rew, term, trunc, _ = vec.step(acts)
        res = cpp.step([a.astype(np.float64).tolist() for a in acts])
        assert [r[0] for r in res] == list(rew)
        assert [r[1] for r in res] == list(term) and [r[2] for r in res] == list(trunc)
        resets += int(term.sum() + trunc.sum())
    assert resets > 0


@pytest.mark.skipif("mujoco" not in anymorph.physics_choices(), reason="built without MuJoCo")
def test_mujoco_vector_env_equals_the_cpp_vec_env():
    vec = anymorph.make_vec(BODIES, seed=4, physics="mujoco")
    cpp = anymorph._core.CppVecEnv(BODIES, 2, 4, "mujoco")
    obs, _ = vec.reset()
    rng = np.random.default_rng(3)
    for _ in range(100):
        acts = random_actions(vec, rng)
        obs, rew, *_ = vec.step(acts)
        res = cpp.step([a.astype(np.float64).tolist() for a in acts])
        assert [r[0] for r in res] == list(rew)
    assert all(np.array_equal(obs[i], cpp.obs(i)) for i in range(len(BODIES)))
    bullet = anymorph._core.CppVecEnv(BODIES, 2, 4)
    assert not np.array_equal(bullet.obs(1), cpp.obs(1))


def test_thread_count_does_not_change_results():
    def run(threads):
        vec = anymorph.make_vec(BODIES, seed=3, threads=threads)
        obs, _ = vec.reset()
        rng = np.random.default_rng(0)
        for _ in range(50):
            obs, *_ = vec.step(random_actions(vec, rng))
        return np.concatenate(obs)

    assert np.array_equal(run(1), run(2))


def test_bad_actions_raise_and_move_no_body():
    vec = anymorph.make_vec(BODIES, seed=0)
    with pytest.raises(RuntimeError, match="before reset"):
        vec.step(vec.sample_actions())
    obs0, _ = vec.reset()
    acts = [np.zeros(s.shape, np.float32) for s in vec.action_spaces]
    with pytest.raises(ValueError, match="2 actions for 3 bodies"):
        vec.step(acts[:2])
    bad = list(acts)
    bad[1] = np.zeros(5, np.float32)
    with pytest.raises(ValueError, match=r"body 1 \('walker_7_main'\).*\(5,\).*\(6,\)"):
        vec.step(bad)
    bad[1] = np.full(6, np.inf, np.float32)
    with pytest.raises(ValueError, match="walker_7_main.*not finite"):
        vec.step(bad)
    # Nothing moved: the next good step equals a fresh vector env's first step.
    fresh = anymorph.make_vec(BODIES, seed=0)
    fresh.reset()
    got, ref = vec.step(acts)[0], fresh.step(acts)[0]
    assert all(np.array_equal(a, b) for a, b in zip(got, ref))


def test_make_vec_arguments():
    with pytest.raises(ValueError, match="task"):
        anymorph.make_vec()
    with pytest.raises(anymorph.MorphologyError):
        anymorph.make_vec(task="no_such_task")
    with pytest.raises(ValueError, match="physics"):
        anymorph.make_vec(BODIES, physics="havok")
    with anymorph.make_vec(BODIES, seed=0) as vec:
        vec.reset()
    with pytest.raises(RuntimeError, match="closed"):
        vec.step(vec.sample_actions())
