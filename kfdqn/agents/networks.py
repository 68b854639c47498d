"""The value and policy networks: a plain MLP and the Dueling head."""

from __future__ import annotations

import torch
from torch import nn


def mlp(in_dim: int, out_dim: int, hidden: list[int] | tuple[int, ...]) -> nn.Sequential:
    """Linear–ReLU layers of the given hidden sizes, then a linear output layer."""
    layers: list[nn.Module] = []
    width = in_dim
    for size in hidden:
        layers += [nn.Linear(width, size), nn.ReLU()]
        width = size
    layers.append(nn.Linear(width, out_dim))
    return nn.Sequential(*layers)


class DuelingQNet(nn.Module):
    """Q(s, a) = V(s) + A(s, a) − mean_a A(s, a) over a shared trunk (paper eq. 33,
    with the usual mean-subtraction that makes V and A identifiable)."""

    def __init__(self, in_dim: int, n_actions: int, hidden: list[int] | tuple[int, ...]):
        super().__init__()
        layers: list[nn.Module] = []
        width = in_dim
        for size in hidden:
            layers += [nn.Linear(width, size), nn.ReLU()]
            width = size
        self.trunk = nn.Sequential(*layers)
        self.value = nn.Linear(width, 1)
        self.advantage = nn.Linear(width, n_actions)

    def forward(self, obs_BD: torch.Tensor) -> torch.Tensor:
        features_BH = self.trunk(obs_BD)
        advantage_BA = self.advantage(features_BH)
        return self.value(features_BH) + advantage_BA - advantage_BA.mean(dim=1, keepdim=True)


def q_network(in_dim: int, n_actions: int, hidden: list[int], dueling: bool = False) -> nn.Module:
    return DuelingQNet(in_dim, n_actions, hidden) if dueling else mlp(in_dim, n_actions, hidden)
