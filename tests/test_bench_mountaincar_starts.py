"""benchmarks/mountaincar_starts.py replays MountainCar's test episodes in its own copy
of the dynamics: that copy must be the env's, and its starts must be `kfdqn eval`'s."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "mountaincar_starts.py"


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("mountaincar_starts", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_written_out_dynamics_follow_the_env(script):
    script.check_dynamics(list(np.linspace(-0.6, -0.4, 20)), seed=3)


def test_starts_are_those_of_the_eval_episodes(script):
    starts = script.test_starts(5, seed=1)
    env = gymnasium.make("MountainCar-v0")
    for index, start in enumerate(starts):
        obs, _ = env.reset(seed=1 if index == 0 else None)
        assert obs[0] == np.float32(start)
    env.close()


def test_reference_is_the_best_of_its_bang_bang_policies(script):
    # From x0 = -0.45, pushing left first is the shorter way up (one swing less).
    push_right_now = script.bang_bang_return(-0.45, 2, 0)
    push_left_first = script.bang_bang_return(-0.45, 0, 10)
    assert push_left_first > push_right_now
    assert script.reference_return(-0.45) >= push_left_first
