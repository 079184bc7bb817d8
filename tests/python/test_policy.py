"""anymorph.load_actor: act against the C++ evaluator and the CLI, batching, in-place buffers,
the weights dict (PyTorch names, views of the actor's buffer, round trip), bad files."""

import json
import os
import re
import struct
import subprocess
import sys

import numpy as np
import pytest

import anymorph
from conftest import PRETRAINED, SOURCE_DIR, cli_json


def read_safetensors(path):
    """The file's tensors as float32 arrays, read with nothing but json and numpy."""
    raw = open(path, "rb").read()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8:8 + n])
    meta = header.pop("__metadata__", {})
    data = raw[8 + n:]
    out = {}
    for name, t in header.items():
        assert t["dtype"] == "F32"
        a, b = t["data_offsets"]
        out[name] = np.frombuffer(data[a:b], np.float32).reshape(t["shape"])
    return out, meta


def episode_return(actor, name, seed):
    """One deterministic episode, as `anymorph act` / eval run it (seed = its episode seed)."""
    env = anymorph.make(name, observation=actor.observation_layout)
    obs, _ = env.reset(seed=seed)
    ret, n = 0.0, 0
    while True:
        obs, r, term, trunc, _ = env.step(actor.act(env, obs))
        ret, n = ret + r, n + 1
        if term or trunc:
            return ret, n


def test_act_shapes_dtypes_and_the_ways_to_name_a_body(cheetah_actor_path):
    actor = anymorph.load_actor(str(cheetah_actor_path))
    assert actor.family == "anymorph"
    env = anymorph.make("cheetah_7_full", seed=0)
    obs, _ = env.reset()
    a = actor.act("cheetah_7_full", obs)
    assert a.dtype == np.float32 and a.shape == (6,) and np.all(np.abs(a) <= 1)
    assert np.array_equal(a, actor.act(env, obs))
    assert np.array_equal(a, actor.act(env.morphology, obs))
    assert np.array_equal(a, actor.act("cheetah_7_full", obs.astype(np.float64)))
    batch = np.stack([obs, obs * 0.5, obs + 0.1, obs, obs * 2])
    out = actor.act(env, batch)
    assert out.shape == (5, 6) and out.dtype == np.float32
    for i in range(5):
        assert np.allclose(out[i], actor.act(env, batch[i]), atol=1e-6)
    assert np.array_equal(out[0], out[3])
    assert actor.act(env, np.zeros((0, 133), np.float32)).shape == (0, 6)


def test_act_writes_into_out(cheetah_actor_path):
    actor = anymorph.load_actor(str(cheetah_actor_path))
    obs = np.random.default_rng(0).normal(size=(4, 133)).astype(np.float32)
    buf = np.empty((4, 6), np.float32)
    assert actor.act("cheetah_7_full", obs, out=buf) is buf
    assert np.array_equal(buf, actor.act("cheetah_7_full", obs))
    with pytest.raises(ValueError, match="out must be"):
        actor.act("cheetah_7_full", obs, out=np.empty((4, 6), np.float64))


def test_act_errors_name_the_body_and_the_sizes(cheetah_actor_path):
    actor = anymorph.load_actor(str(cheetah_actor_path))
    with pytest.raises(ValueError, match=r"cheetah_7_full.*\(132,\).*\(133,\) or \(B, 133\)"):
        actor.act("cheetah_7_full", np.zeros(132, np.float32))
    with pytest.raises(ValueError, match=r"hopper_5.*\(133,\).*\(95,\)"):
        actor.act("hopper_5", np.zeros(133, np.float32))
    obs = np.zeros((3, 133), np.float32)
    obs[2, 7] = np.inf
    with pytest.raises(ValueError, match=r"cheetah_7_full.*non-finite value \(inf\) at row 2, index 7"):
        actor.act("cheetah_7_full", obs)
    with pytest.raises(ValueError, match=r"non-finite value \(nan\) at index 5"):
        actor.act("cheetah_7_full", np.where(np.arange(133) == 5, np.nan, 0).astype(np.float32))


def test_episode_return_equals_anymorph_act(cheetah_actor_path):
    """Same weights, same body, same seed: the return `anymorph act` prints (C++ evaluator,
    episode seed 1000003) equals the one of a loop over actor.act and env.step."""
    for name in ("cheetah_7_full", "cheetah_4_front"):
        ref = cli_json("act", "--weights", cheetah_actor_path, "--morph", name, "--episodes", 1,
                       "--json")
        ret, n = episode_return(anymorph.load_actor(str(cheetah_actor_path)), name, 1_000_003)
        assert n == ref["morphs"][0]["lengths"][0]
        assert ret == pytest.approx(ref["morphs"][0]["returns"][0], rel=1e-5)


def test_state_dict_has_the_files_names_and_values(cheetah_actor_path):
    actor = anymorph.load_actor(str(cheetah_actor_path))
    sd = actor.state_dict()
    ref, meta = read_safetensors(cheetah_actor_path)
    assert list(sd) == list(actor.state_dict())
    assert set(sd) == set(ref) and "obs_embedding.weight" in sd
    for k, v in sd.items():
        assert v.dtype == np.float32 and v.shape == ref[k].shape and np.array_equal(v, ref[k])
    assert actor.metadata["kind"] == meta["kind"] == "actor"
    assert sum(v.size for v in sd.values()) == actor.num_params


def test_state_dict_is_a_read_only_view_not_a_copy(cheetah_actor_path):
    actor = anymorph.load_actor(str(cheetah_actor_path))
    a, b = actor.state_dict(), actor.state_dict()
    for k in a:
        assert np.shares_memory(a[k], b[k]) and not a[k].flags.writeable
    del actor
    assert np.isfinite(a["head.weight"]).all()  # the views keep the actor alive


def test_weights_round_trip(cheetah_actor_path, tmp_path):
    actor = anymorph.load_actor(str(cheetah_actor_path))
    obs = anymorph.make("cheetah_2_back", seed=0).reset()[0]
    before = actor.act("cheetah_2_back", obs)
    original = {k: v.copy() for k, v in actor.state_dict().items()}
    changed = {k: v * 0.5 for k, v in original.items()}
    view = actor.state_dict()["head.weight"]
    actor.load_state_dict(changed)
    assert np.array_equal(view, changed["head.weight"])  # views follow the weights
    assert not np.array_equal(actor.act("cheetah_2_back", obs), before)
    actor.load_state_dict({k: v.astype(np.float64) for k, v in original.items()})
    assert np.array_equal(actor.act("cheetah_2_back", obs), before)
    path = str(tmp_path / "copy.safetensors")
    actor.save(path)
    assert open(path, "rb").read() == open(cheetah_actor_path, "rb").read()
    again = anymorph.load_actor(path)
    assert np.array_equal(again.act("cheetah_2_back", obs), before)


def test_load_state_dict_lists_every_problem(cheetah_actor_path):
    actor = anymorph.load_actor(str(cheetah_actor_path))
    sd = {k: v.copy() for k, v in actor.state_dict().items()}
    del sd["head.bias"]
    sd["head.weight"] = sd["head.weight"][:, :-1]
    sd["extra"] = np.zeros(3)
    with pytest.raises(ValueError) as e:
        actor.load_state_dict(sd)
    msg = str(e.value)
    assert "missing 'head.bias'" in msg and "'head.weight' has shape" in msg
    assert "unexpected 'extra'" in msg
    del sd["extra"]
    sd["head.bias"] = actor.state_dict()["head.bias"]
    sd["head.weight"] = actor.state_dict()["head.weight"].copy()
    sd["head.weight"][0, 2] = np.nan
    with pytest.raises(ValueError, match=r"'head.weight' holds a non-finite value at flat index 2"):
        actor.load_state_dict(sd)
    sd["head.weight"] = actor.state_dict()["head.weight"]
    actor.load_state_dict(dict(sd, extra=np.zeros(1)), strict=False)


def test_bad_actor_files_raise(tmp_path, cheetah_actor_path):
    with pytest.raises(FileNotFoundError):
        anymorph.load_actor(str(tmp_path / "none.safetensors"))
    raw = open(cheetah_actor_path, "rb").read()
    for name, data in (("short", raw[: len(raw) // 2]), ("junk", b"not a safetensors file"),
                       ("empty", b"")):
        p = tmp_path / (name + ".safetensors")
        p.write_bytes(data)
        with pytest.raises(RuntimeError, match=name):
            anymorph.load_actor(str(p))


def test_run_directory_loads_its_actor():
    a = anymorph.load_actor(str(PRETRAINED / "walkers"))
    b = anymorph.load_actor(str(PRETRAINED / "walkers" / "actor.safetensors"))
    # The layout the actor was trained with, as its run's config records it (none: benchmark).
    config = (PRETRAINED / "walkers" / "config.toml").read_text()
    m = re.search(r'^observation = "(\w+)"', config, re.M)
    assert a.observation_layout == b.observation_layout == (m.group(1) if m else "benchmark")
    obs = anymorph.make("walker_7_main", seed=0).reset()[0]
    assert np.array_equal(a.act("walker_7_main", obs), b.act("walker_7_main", obs))


def test_torch_interop_example():
    pytest.importorskip("torch")
    r = subprocess.run([sys.executable, str(SOURCE_DIR / "examples" / "torch_interop.py")],
                       capture_output=True, text=True, env=dict(os.environ))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "match" in r.stdout
