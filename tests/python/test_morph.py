"""anymorph.morphologies / morphology / generate / random against the CLI's `morph` commands,
read-only morphology objects, and MJCF errors as Python exceptions with the line."""

import json

import numpy as np
import pytest

import anymorph
from conftest import cli, cli_json

BAD_XML = """<mujoco model="bad">
  <worldbody>
    <body name="torso" pos="0 0 1">
      <joint name="rootx" type="slide" axis="1 0 0"/>
      <geom type="capsule" size="oops"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_names_tasks_and_splits():
    names = anymorph.morphologies()
    assert len(names) == 32 and names[0] == "cheetah_7_full"
    assert "cheetahs" in anymorph.tasks()
    train, test = anymorph.morphologies("cheetahs", "train"), anymorph.morphologies("cheetahs", "test")
    assert train and test and not set(train) & set(test)
    assert anymorph.morphologies("cheetahs") == train + test
    with pytest.raises(ValueError, match="needs a task"):
        anymorph.morphologies(split="train")
    with pytest.raises(ValueError, match="split"):
        anymorph.morphologies("cheetahs", "validation")
    with pytest.raises(anymorph.MorphologyError, match="cheetahs"):
        anymorph.morphologies("cheetas")


def test_morphology_matches_morph_show_json():
    m = anymorph.morphology("walker_5_main")
    ref = cli_json("morph", "show", "walker_5_main", "--json")
    assert m.name == ref["name"] and m.family == ref["family"]
    assert list(m.bodies) == [b["name"] for b in ref["bodies"]]
    assert list(m.parents) == [b["parent"] for b in ref["bodies"]]
    assert np.allclose(m.masses, [b["mass"] for b in ref["bodies"]], rtol=1e-15)
    assert m.total_mass == pytest.approx(ref["total_mass"], rel=1e-15)
    assert list(m.obs_tokens) == ref["observation_tokens"]
    assert sorted(m.act_tokens) == sorted(ref["action_tokens"])
    assert len(m.joints) == sum(len(b["joints"]) for b in ref["bodies"])
    assert [j["name"] for j in m.joints] == [j["name"] for b in ref["bodies"] for j in b["joints"]]
    assert {x["name"] for x in m.motors} == {x["name"] for x in ref["motors"]}
    assert m.obs_size == ref["observation_size"] and m.act_size == len(ref["motors"])
    for x, body in zip(m.motors, m.motor_bodies):
        assert x["body"] == body and m.joints[[j["name"] for j in m.joints].index(x["joint"])]["body"] == body


def test_morphology_is_read_only():
    m = anymorph.morphology("cheetah_7_full")
    with pytest.raises(AttributeError):
        m.name = "other"
    with pytest.raises(ValueError):
        m.masses[0] = 1.0
    with pytest.raises(ValueError):
        m.obs_tokens[0] = 1
    m.joints[0]["name"] = "changed"  # a copy: the morphology keeps its own
    assert m.joints[0]["name"] != "changed"


def test_generate_matches_the_cli_and_keeps_the_order(tmp_path):
    cli("morph", "generate", "--template", "cheetah_7_full", "--prune", "bfoot", "--scale",
        "fthigh=1.2", "--splice", "fshin", "--name", "mine", "--out", tmp_path / "cli")
    path = anymorph.generate("cheetah_7_full", prune="bfoot", scale={"fthigh": 1.2},
                             splice="fshin", name="mine", out=tmp_path / "py")
    assert open(path).read() == (tmp_path / "cli" / "mine.xml").read_text()
    text = anymorph.generate("cheetah_7_full", prune="bfoot", scale={"fthigh": 1.2},
                             splice="fshin", name="mine")
    assert text == open(path).read()
    explicit = anymorph.generate("cheetah_7_full", ops=[("prune", "bfoot"),
                                                        ("scale", "fthigh", 1.2),
                                                        ("splice", "fshin")], name="mine")
    assert explicit == text
    # Scaling then pruning the same limb differs from pruning first only in the recipe; the
    # order is the keywords' order.
    a = anymorph.parse_mjcf(anymorph.generate("cheetah_7_full", scale={"bthigh": 1.5},
                                              prune="bfoot"))
    b = anymorph.parse_mjcf(anymorph.generate("cheetah_7_full", prune="bfoot",
                                              scale={"bthigh": 1.5}))
    assert len(a.bodies) == len(b.bodies) == 6
    with pytest.raises(TypeError, match="prune, splice, scale"):
        anymorph.generate("cheetah_7_full", remove="bfoot")
    with pytest.raises(anymorph.MorphologyError, match="nobody"):
        anymorph.generate("cheetah_7_full", prune="nobody")


def test_random_matches_the_cli(tmp_path):
    cli("morph", "random", "--family", "walker", "--count", 3, "--seed", 4, "--out",
        tmp_path / "cli")
    paths = anymorph.random("walker", 3, 4, out=tmp_path / "py")
    assert len(paths) == 3
    for p in paths:
        name = p.split("/")[-1]
        assert open(p).read() == (tmp_path / "cli" / name).read_text()
    assert anymorph.random("walker", 3, 4) == [open(p).read() for p in paths]
    assert anymorph.random("walker", 3, 5) != anymorph.random("walker", 3, 4)


def test_length_variants_match_the_cli(tmp_path):
    cli("morph", "lengths", "--from", "walker_4_main", "--count", 2, "--seed", 6, "--spread",
        0.1, "--out", tmp_path / "cli")
    paths = anymorph.lengths("walker_4_main", 2, 6, 0.1, out=tmp_path / "py")
    assert [p.split("/")[-1] for p in paths] == ["walker_4_main_len6_0.xml",
                                                  "walker_4_main_len6_1.xml"]
    for p in paths:
        assert open(p).read() == (tmp_path / "cli" / p.split("/")[-1]).read_text()
    body = anymorph.morphology(paths[0])
    assert body.family == "walker"
    assert body.base == "walker_4_main"
    assert anymorph.morphology("walker_4_main").base is None
    assert anymorph.lengths(anymorph.morphology("walker_4_main"), 2, 6, 0.1) == \
        [open(p).read() for p in paths]
    with pytest.raises(anymorph.MorphologyError, match="spread"):
        anymorph.lengths("walker_4_main", 1, 6, 0.95)


def test_bad_mjcf_and_paths_raise_python_exceptions(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text(BAD_XML)
    with pytest.raises(anymorph.MorphologyError, match=r"bad\.xml:5"):
        anymorph.morphology(str(bad))
    with pytest.raises(ValueError, match=r"bad\.xml:5"):  # MorphologyError is a ValueError
        anymorph.make(str(bad))
    with pytest.raises(anymorph.MorphologyError, match="<string>:5"):
        anymorph.parse_mjcf(BAD_XML)
    with pytest.raises(anymorph.MorphologyError):
        anymorph.parse_mjcf("<mujoco><worldbody>")
    with pytest.raises(FileNotFoundError, match="nowhere.xml"):
        anymorph.make(str(tmp_path / "nowhere.xml"))
    with pytest.raises(TypeError):
        anymorph.make(42)
