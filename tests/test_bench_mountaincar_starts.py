"""benchmarks/mountaincar_starts.py replays MountainCar's test episodes in its own copy
of the dynamics: that copy must be the env's, and its starts must be `kfdqn eval`'s."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from benchmark_scripts import load_benchmark


@pytest.fixture(scope="module")
def script():
    return load_benchmark("mountaincar_starts")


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
