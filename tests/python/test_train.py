"""anymorph.train / anymorph.evaluate: the C++ trainer and evaluator from Python, flags mapped
onto Td3Config's names with clear errors, results as dicts that equal the CLI's."""

import pytest

import anymorph
from conftest import PRETRAINED, cli_json

# tests/rl/tiny_run.h's run: one small cheetah, the tiny preset, 300 steps.
TINY = dict(morphs=["cheetah_2_back"], preset="tiny", steps=300, start_steps=100,
            max_episode_steps=50, checkpoint_every=100, batch_size=16, threads=1, seed=3)


def test_train_returns_the_run_and_evaluate_equals_the_cli(tmp_path):
    out = tmp_path / "run"
    r = anymorph.train(out=out, **TINY)
    assert r["env_steps"] >= 300 and r["updates"] > 0 and r["rounds"] > 0
    assert set(r["last_returns"]) == {"cheetah_2_back"}
    assert r["config"]["preset"] == "tiny" and r["config"]["steps"] == 300
    assert r["config"]["lr"] == anymorph.train_flags()["lr"][0]  # untouched flags: defaults
    assert r["log"]["step"][-1] == r["env_steps"] and "return/cheetah_2_back" in r["log"]
    assert (out / "actor.safetensors").exists() and (out / "config.toml").exists()

    ev = anymorph.evaluate(out, split="train", episodes=2)
    ref = cli_json("eval", "--run", out, "--split", "train", "--episodes", 2, "--json")
    assert ev["split"] == "train" and ev["policy"] == "actor"
    got = ev["morphs"]["cheetah_2_back"]
    assert got["returns"] == pytest.approx(ref["morphs"][0]["returns"], rel=1e-5)
    assert got["lengths"] == ref["morphs"][0]["lengths"]
    assert ev["overall"]["mean"] == pytest.approx(ref["overall_mean_return"], rel=1e-5)

    # Resume with a larger budget continues the same run.
    r2 = anymorph.train(out=out, resume=True, steps=400)
    assert r2["env_steps"] >= 400 and r2["config"]["seed"] == 3


def test_a_sweep_is_a_python_loop(tmp_path):
    results = {lr: anymorph.train(out=tmp_path / f"lr{lr}", **dict(TINY, lr=lr, steps=200))
               for lr in (1e-3, 1e-4)}
    assert {r["config"]["lr"] for r in results.values()} == {1e-3, 1e-4}


def test_unknown_or_mistyped_flags_are_clear_errors(tmp_path):
    with pytest.raises(TypeError, match="unknown flag 'learning_rate'.*batch_size.*lr"):
        anymorph.train(out=tmp_path / "x", learning_rate=1e-3)
    with pytest.raises(TypeError, match=r"train\(batch_size=...\): expected an int"):
        anymorph.train(out=tmp_path / "x", batch_size=16.5)
    with pytest.raises(TypeError, match=r"train\(morphs=...\): expected a list of str"):
        anymorph.train(out=tmp_path / "x", morphs=[1, 2])
    with pytest.raises(ValueError, match="model"):
        anymorph.train(out=tmp_path / "x", **dict(TINY, model="resnet"))
    assert not (tmp_path / "x").exists()


def test_evaluate_sources_and_policies(cheetah_actor_path):
    actor = anymorph.load_actor(str(cheetah_actor_path))
    by_file = anymorph.evaluate(str(cheetah_actor_path), morphs=["cheetah_2_back"], episodes=2)
    by_object = anymorph.evaluate(actor, morphs=["cheetah_2_back"], episodes=2)
    assert by_file["morphs"] == by_object["morphs"] and by_file["split"] == "morphs"
    run = anymorph.evaluate(PRETRAINED / "cheetahs", split="test", episodes=1, policy="all")
    assert set(run) == {"actor", "random", "zero"}
    assert set(run["zero"]["morphs"]) == set(anymorph.morphologies("cheetahs", "test"))
    zero = anymorph.evaluate(task="cheetahs", split="test", policy="zero", episodes=1)
    assert zero["morphs"] == run["zero"]["morphs"]
    with pytest.raises(ValueError, match="needs a run"):
        anymorph.evaluate(task="cheetahs")
    with pytest.raises(ValueError, match="policy"):
        anymorph.evaluate(actor, task="cheetahs", policy="greedy")
    with pytest.raises(FileNotFoundError):
        anymorph.evaluate("no/such/run", task="cheetahs")


@pytest.mark.skipif("mujoco" not in anymorph.physics_choices(), reason="built without MuJoCo")
def test_evaluate_on_another_physics_equals_the_cli(cheetah_actor_path):
    ev = anymorph.evaluate(str(cheetah_actor_path), morphs=["cheetah_2_back"], episodes=2,
                           physics="mujoco")
    ref = cli_json("eval", "--weights", cheetah_actor_path, "--morphs", "cheetah_2_back",
                   "--episodes", 2, "--physics", "mujoco", "--json")
    assert ev["physics"] == ref["physics"] == "mujoco"
    assert ev["morphs"]["cheetah_2_back"]["returns"] == pytest.approx(
        ref["morphs"][0]["returns"], rel=1e-5)
    assert anymorph.evaluate(str(cheetah_actor_path), morphs=["cheetah_2_back"],
                             episodes=1)["physics"] == "bullet"


def test_reproduce_retrains_a_run_and_finds_where_its_log_departs(tmp_path):
    run = tmp_path / "run"
    anymorph.train(out=run, **TINY)
    same = anymorph.reproduce(run, out=tmp_path / "again")
    assert same["reproduced"] and same["rows_compared"] >= 2 and "departs_at" not in same
    assert anymorph.reproduce(run, against=tmp_path / "again")["reproduced"]
    # A changed loss in the run's log: the first row and column that differ, both values.
    lines = (run / "log.csv").read_text().splitlines()
    header = lines[0].split(",")
    row = lines[2].split(",")
    row[header.index("critic_loss")] = "7.5"
    lines[2] = ",".join(row)
    (run / "log.csv").write_text("\n".join(lines) + "\n")
    d = anymorph.reproduce(run, against=tmp_path / "again")
    assert not d["reproduced"] and d["departs_at"] == 2 and d["column"] == "critic_loss"
    assert d["run_value"] == "7.5"
    with pytest.raises(ValueError, match="against="):
        anymorph.reproduce(run, against=tmp_path / "again", steps=100)
    with pytest.raises(ValueError, match="already holds a log.csv"):
        anymorph.reproduce(run, out=tmp_path / "again")
