"""The learners: DQN and its variants, KFDQN, REINFORCE and Actor-Critic."""

from __future__ import annotations

import numpy as np
import torch

from kfdqn.agents.base import Agent
from kfdqn.training.config import TrainConfig


def build_agent(config: TrainConfig, obs_dim: int, n_actions: int, rng: np.random.Generator,
                knowledge: torch.nn.Module | None = None) -> Agent:
    """The agent `config.algo` names. KFDQN needs the compiled `knowledge`."""
    from kfdqn.agents.dqn import DQNAgent
    from kfdqn.agents.kfdqn import KFDQNAgent
    from kfdqn.agents.policy_gradient import ActorCriticAgent, ReinforceAgent

    algo = config.algo
    if algo == "kfdqn":
        if knowledge is None:
            raise ValueError("KFDQN needs a compiled knowledge module")
        return KFDQNAgent(obs_dim, n_actions, config, rng, knowledge)
    if algo == "dqn":
        return DQNAgent(obs_dim, n_actions, config, rng)
    if algo == "double-dqn":
        return DQNAgent(obs_dim, n_actions, config, rng, double=True)
    if algo == "dueling-dqn":
        return DQNAgent(obs_dim, n_actions, config, rng, dueling=True)
    if algo == "reinforce":
        return ReinforceAgent(obs_dim, n_actions, config, rng)
    if algo == "actor-critic":
        return ActorCriticAgent(obs_dim, n_actions, config, rng)
    raise ValueError(f"unknown algo {algo!r}")


__all__ = ["Agent", "build_agent"]
