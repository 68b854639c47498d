"""The learners: DQN and its variants, KFDQN, REINFORCE and Actor-Critic."""

from __future__ import annotations

import numpy as np
import torch

from kfdqn.agents.base import Agent
from kfdqn.training.config import TrainConfig


def build_agent(config: TrainConfig, obs_dim: int, n_actions: int, rng: np.random.Generator,
                knowledge: torch.nn.Module | None = None, obs_bounds=None) -> Agent:
    """The agent `config.algo` names. KFDQN needs the compiled `knowledge`. `obs_bounds`
    (low, high) of the observation space is used when `config.normalize_obs` is on."""
    from kfdqn.agents.dqn import DQNAgent
    from kfdqn.agents.kfdqn import KFDQNAgent
    from kfdqn.agents.policy_gradient import ActorCriticAgent, ReinforceAgent

    algo = config.algo
    if algo == "kfdqn":
        if knowledge is None:
            raise ValueError("KFDQN needs a compiled knowledge module")
        return KFDQNAgent(obs_dim, n_actions, config, rng, knowledge, obs_bounds)
    if algo == "dqn":
        return DQNAgent(obs_dim, n_actions, config, rng, obs_bounds=obs_bounds)
    if algo == "double-dqn":
        return DQNAgent(obs_dim, n_actions, config, rng, double=True, obs_bounds=obs_bounds)
    if algo == "dueling-dqn":
        return DQNAgent(obs_dim, n_actions, config, rng, dueling=True, obs_bounds=obs_bounds)
    if algo == "reinforce":
        return ReinforceAgent(obs_dim, n_actions, config, rng, obs_bounds=obs_bounds)
    if algo == "actor-critic":
        return ActorCriticAgent(obs_dim, n_actions, config, rng, obs_bounds=obs_bounds)
    raise ValueError(f"unknown algo {algo!r}")


__all__ = ["Agent", "build_agent"]
