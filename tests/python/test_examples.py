"""The shipped examples run: the CleanRL-style TD3 agent for a few hundred steps through the
Python env, and the README's Python section as written (its training run shrunk)."""

import os
import re
import subprocess
import sys

import pytest

from conftest import SOURCE_DIR


def test_td3_example_runs_a_few_hundred_steps():
    pytest.importorskip("torch")
    r = subprocess.run([sys.executable, str(SOURCE_DIR / "examples" / "td3_single_body.py"),
                        "--steps", "300", "--learning-starts", "100", "--batch-size", "32",
                        "--hidden", "64", "--max-episode-steps", "100"],
                       capture_output=True, text=True, env=dict(os.environ))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "done: 300 steps" in r.stdout
    assert len(re.findall(r"episodic_return=-?[\d.]+, length=100, time limit", r.stdout)) == 3


def test_readme_python_section(tmp_path, monkeypatch):
    readme = (SOURCE_DIR / "README.md").read_text()
    section = readme.split("\n## Python\n", 1)[1].split("\n## ", 1)[0]
    code = re.findall(r"```python\n(.*?)```", section, re.S)
    assert code, "README.md's Python section has no python block"
    src = code[0].replace('"runs/py"', repr(str(tmp_path / "run")))
    src = src.replace("steps=20_000", "steps=300, preset='tiny', start_steps=100, "
                      "max_episode_steps=50, checkpoint_every=100, batch_size=16")
    monkeypatch.chdir(SOURCE_DIR)
    exec(compile(src, "README.md", "exec"), {})
