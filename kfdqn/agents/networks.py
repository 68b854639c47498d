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


class ObsScale(nn.Module):
    """(x − centre) / half-width per observation dimension, from the space's bounds;
    dimensions with an infinite or empty bound pass through unchanged."""

    def __init__(self, low, high) -> None:
        super().__init__()
        low_D = torch.as_tensor(low, dtype=torch.float32)
        high_D = torch.as_tensor(high, dtype=torch.float32)
        finite_D = torch.isfinite(low_D) & torch.isfinite(high_D) & (high_D > low_D)
        centre_D = torch.where(finite_D, (high_D + low_D) / 2, torch.zeros_like(low_D))
        inverse_half_D = torch.where(finite_D, 2 / (high_D - low_D), torch.ones_like(low_D))
        self.register_buffer("centre_D", centre_D)
        self.register_buffer("inverse_half_D", inverse_half_D)

    def forward(self, obs_BD: torch.Tensor) -> torch.Tensor:
        return (obs_BD - self.centre_D) * self.inverse_half_D


def q_network(in_dim: int, n_actions: int, hidden: list[int], dueling: bool = False,
              obs_bounds=None) -> nn.Module:
    """The Q-network; with `obs_bounds` = (low, high) its input is scaled first."""
    net = DuelingQNet(in_dim, n_actions, hidden) if dueling else mlp(in_dim, n_actions, hidden)
    return net if obs_bounds is None else nn.Sequential(ObsScale(*obs_bounds), net)


def policy_network(in_dim: int, out_dim: int, hidden: list[int], obs_bounds=None) -> nn.Module:
    net = mlp(in_dim, out_dim, hidden)
    return net if obs_bounds is None else nn.Sequential(ObsScale(*obs_bounds), net)
