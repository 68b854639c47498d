"""The learners: DQN and its variants, KFDQN, REINFORCE and Actor-Critic.

`build_agent` reads which class learns `config.algo`, and with which options, from the
algorithm registry (kfdqn.config.algorithms); `AGENT_CLASSES` is the other half of that
table: the registry names a class, this package holds it.
"""

from __future__ import annotations

import numpy as np
import torch

from kfdqn.agents.base import Agent
from kfdqn.agents.dqn import DQNAgent
from kfdqn.agents.kfdqn import KFDQNAgent
from kfdqn.agents.policy_gradient import ActorCriticAgent, ReinforceAgent
from kfdqn.config import TrainConfig
from kfdqn.config.algorithms import ALGORITHMS

AGENT_CLASSES: dict[str, type[Agent]] = {
    cls.__name__: cls for cls in (KFDQNAgent, DQNAgent, ReinforceAgent, ActorCriticAgent)}
"""The agent classes by the name the registry gives them."""


def build_agent(config: TrainConfig, obs_dim: int, n_actions: int, rng: np.random.Generator,
                knowledge: torch.nn.Module | None = None, obs_bounds=None) -> Agent:
    """The agent `config.algo` names. An algorithm that needs rules (KFDQN) needs the
    compiled `knowledge`. `obs_bounds` (low, high) of the observation space is used when
    `config.normalize_obs` is on."""
    spec = ALGORITHMS.get(config.algo)
    if spec is None:
        raise ValueError(f"unknown algo {config.algo!r}")
    agent_class = AGENT_CLASSES[spec.agent]
    if spec.needs_rules:
        if knowledge is None:
            raise ValueError(f"{spec.name} needs a compiled knowledge module")
        return agent_class(obs_dim, n_actions, config, rng, knowledge, obs_bounds,
                           **spec.options)
    return agent_class(obs_dim, n_actions, config, rng, obs_bounds=obs_bounds, **spec.options)


__all__ = ["AGENT_CLASSES", "Agent", "build_agent"]
