"""Shared by the Python suites: where the sources and the CLI binary are (ctest sets
ANYMORPH_SOURCE_DIR and ANYMORPH_BIN; run by hand from the repository root, the defaults fit),
and a runner for the real `anymorph` binary to compare against."""

import json
import os
import pathlib
import subprocess

import pytest

SOURCE_DIR = pathlib.Path(os.environ.get("ANYMORPH_SOURCE_DIR",
                                         pathlib.Path(__file__).resolve().parents[2]))
BIN = os.environ.get("ANYMORPH_BIN", str(SOURCE_DIR / "build" / "tools" / "anymorph"))
PRETRAINED = SOURCE_DIR / "pretrained"


def cli(*args, check=True):
    """Runs `anymorph ARGS`; returns its stdout (fails the test on a non-zero exit)."""
    r = subprocess.run([BIN, *map(str, args)], capture_output=True, text=True)
    if check and r.returncode != 0:
        pytest.fail(f"anymorph {' '.join(map(str, args))} exited {r.returncode}:\n{r.stderr}")
    return r.stdout


def cli_json(*args):
    return json.loads(cli(*args))


@pytest.fixture
def cheetah_actor_path():
    return PRETRAINED / "cheetahs" / "actor.safetensors"
