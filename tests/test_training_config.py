"""The training config: paper defaults per env, TOML round trip, typed overrides."""

from __future__ import annotations

import pytest

from kfdqn.config import (
    FIELD_NAMES,
    TrainConfig,
    apply_overrides,
    default_config,
    dumps_toml,
    load_config_file,
    parse_set_options,
)
from kfdqn.errors import ConfigError


def test_paper_defaults_per_env():
    cartpole = default_config("CartPole-v0", "kfdqn")
    assert (cartpole.net_arch, cartpole.learning_rate, cartpole.gamma) == ([128], 2e-3, 0.98)
    assert (cartpole.buffer_size, cartpole.learning_starts, cartpole.batch_size) == (
        10_000, 500, 64)
    assert (cartpole.h1, cartpole.h2, cartpole.m_start, cartpole.m_end) == (0.1, 0.08, 0.95, 0.35)
    assert (cartpole.guided_episodes, cartpole.exploration_final_eps, cartpole.episodes) == (
        50, 0.01, 500)
    car = default_config("MountainCar-v0", "kfdqn")
    assert (car.h1, car.h2, car.m_start, car.m_end) == (0.4, 0.6, 0.8, 0.8)
    # The knowledge update's own step size on MountainCar (ours; the paper gives none).
    assert (car.learning_rate, car.knowledge_learning_rate) == (2e-3, 5e-5)
    robot = default_config("robot-obstacle", "kfdqn")
    assert (robot.learning_rate, robot.gamma, robot.learning_starts, robot.batch_size) == (
        1e-4, 0.99, 1500, 256)
    assert robot.episodes == 1000 and default_config("robot-goal").episodes == 500
    other = default_config("Acrobot-v1", "dqn")
    assert other.exploration_initial_eps == 1.0 and other.exploration_final_eps == 0.05


def test_toml_round_trip(tmp_path):
    config = default_config("MountainCar-v0", "kfdqn")
    config.ablations = ["no-hyl", "no-update"]
    config.net_arch = [64, 32]
    path = tmp_path / "config.toml"
    path.write_text(dumps_toml(config))
    assert load_config_file(path, base=TrainConfig()) == config


def test_set_values_are_typed():
    values = parse_set_options(["gamma=0.9", "net_arch=256,256", "ablations=no-hyas",
                                "learn_memberships=true", "episodes=20"])
    config = apply_overrides(default_config("CartPole-v0"), values)
    assert (config.gamma, config.net_arch, config.ablations) == (0.9, [256, 256], ["no-hyas"])
    assert config.learn_memberships is True and config.episodes == 20


@pytest.mark.parametrize("bad", [["episodes=many"], ["gamma=2"], ["ablations=no-such"],
                                 ["algo=ppo"], ["nonsense=1"], ["gamma"],
                                 ["knowledge_anchor=-1"], ["knowledge_anchor=nan"],
                                 ["guided_share=1.5"], ["guided_share=-0.1"]])
def test_bad_values_are_config_errors(bad):
    with pytest.raises(ConfigError) as caught:
        apply_overrides(default_config("CartPole-v0"), parse_set_options(bad)).validate()
    assert caught.value.hint


def test_every_field_has_a_docstring():
    import inspect

    source = inspect.getsource(TrainConfig)
    for name in FIELD_NAMES:
        after = source.split(f"    {name}:", 1)[1].split("\n", 2)[1].strip()
        assert after.startswith('"""'), f"{name} has no docstring"


def test_normalize_obs_scales_the_network_input_only():
    import numpy as np
    import torch

    from kfdqn.agents.networks import ObsScale

    scale = ObsScale(np.array([-1.2, -0.07, -np.inf]), np.array([0.6, 0.07, np.inf]))
    out = scale(torch.tensor([[-1.2, 0.07, 5.0], [0.6, 0.0, -3.0]]))
    assert out.flatten().tolist() == pytest.approx([-1.0, 1.0, 5.0, 1.0, 0.0, -3.0])
