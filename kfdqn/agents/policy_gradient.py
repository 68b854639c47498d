"""REINFORCE and one-step Actor-Critic baselines (on-policy, one update per episode).

Both keep the episode's transitions in preallocated arrays and update once at its end:
REINFORCE on the discounted Monte-Carlo returns, Actor-Critic on the one-step TD error
of a learned state value (bootstrapping through truncation unless
`terminal_on_truncation`). Actions are sampled with the agent's own numpy RNG, so runs
are reproducible and resumable.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from kfdqn.agents.base import Agent, obs_tensor
from kfdqn.agents.networks import policy_network
from kfdqn.config import TrainConfig

_INITIAL_CAPACITY = 1024


class _EpisodeBuffer:
    """The current episode's transitions; grows by doubling for long episodes."""

    def __init__(self, obs_dim: int) -> None:
        self.obs_dim = obs_dim
        self._allocate(_INITIAL_CAPACITY)
        self.size = 0

    def _allocate(self, capacity: int) -> None:
        self.obs = np.zeros((capacity, self.obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((capacity, self.obs_dim), dtype=np.float32)
        self.action = np.zeros(capacity, dtype=np.int64)
        self.reward = np.zeros(capacity, dtype=np.float32)
        self.done = np.zeros(capacity, dtype=np.float32)

    def add(self, obs, action, reward, next_obs, done) -> None:
        if self.size == len(self.action):
            old = (self.obs, self.next_obs, self.action, self.reward, self.done)
            self._allocate(2 * len(self.action))
            for new, prev in zip((self.obs, self.next_obs, self.action, self.reward, self.done),
                                 old, strict=True):
                new[: len(prev)] = prev
        i = self.size
        self.obs[i] = obs
        self.next_obs[i] = next_obs
        self.action[i] = action
        self.reward[i] = reward
        self.done[i] = done
        self.size += 1

    def tensors(self) -> tuple[torch.Tensor, ...]:
        n = self.size
        return tuple(torch.from_numpy(a[:n]) for a in
                     (self.obs, self.next_obs, self.action, self.reward, self.done))


class _PolicyAgent(Agent):
    acting_modules = ("policy",)

    def __init__(self, obs_dim: int, n_actions: int, config: TrainConfig,
                 rng: np.random.Generator, obs_bounds=None) -> None:
        super().__init__(rng)
        self.obs_bounds = obs_bounds if config.normalize_obs else None
        self.config = config
        self.n_actions = n_actions
        self.policy = policy_network(obs_dim, n_actions, list(config.net_arch), self.obs_bounds)
        self.episode_buffer = _EpisodeBuffer(obs_dim)
        self.env_steps = 0

    def act(self, obs: np.ndarray) -> int:
        with torch.no_grad():
            probs_A = torch.softmax(self.policy(obs_tensor(obs)), dim=1)[0].numpy()
        cumulative = np.cumsum(probs_A, dtype=np.float64)
        choice = int(np.searchsorted(cumulative, self.rng.random() * cumulative[-1], "right"))
        return min(choice, self.n_actions - 1)

    def greedy_action(self, obs: np.ndarray) -> int:
        with torch.no_grad():
            return int(self.policy(obs_tensor(obs)).argmax(dim=1))

    def observe(self, obs, action, reward, next_obs, terminated, truncated) -> None:
        done = terminated or (truncated and self.config.terminal_on_truncation)
        self.episode_buffer.add(obs, action, reward, next_obs, done)
        self.env_steps += 1

    def end_episode(self) -> dict[str, Any]:
        if self.episode_buffer.size:
            loss = self._update(*self.episode_buffer.tensors())
            self._loss_sum += loss.detach()
            self._loss_count += 1
        self.episode_buffer.size = 0
        return {"stage": "train", "loss": self._take_loss(), "knowledge_loss": None, "m": None}

    def _update(self, obs, next_obs, action, reward, done) -> torch.Tensor:
        raise NotImplementedError


class ReinforceAgent(_PolicyAgent):
    """REINFORCE: loss = −Σ_t log π(a_t|s_t) G_t over the episode."""

    def __init__(self, obs_dim, n_actions, config, rng, obs_bounds=None) -> None:
        super().__init__(obs_dim, n_actions, config, rng, obs_bounds)
        self.optimizer = torch.optim.Adam(self.policy.parameters(), lr=config.learning_rate,
                                          fused=True)

    def _update(self, obs, next_obs, action, reward, done) -> torch.Tensor:
        rewards = reward.numpy()
        returns = np.zeros_like(rewards)
        running = 0.0
        for t in range(len(rewards) - 1, -1, -1):
            running = float(rewards[t]) + self.config.gamma * running
            returns[t] = running
        log_probs_T = F.log_softmax(self.policy(obs), dim=1).gather(1, action.view(-1, 1))
        loss = -(log_probs_T.squeeze(1) * torch.from_numpy(returns)).sum()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return loss

    def state_dict(self) -> dict[str, Any]:
        return {"policy": self.policy.state_dict(), "optimizer": self.optimizer.state_dict(),
                "env_steps": self.env_steps, "rng": self._rng_state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.policy.load_state_dict(state["policy"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.env_steps = int(state["env_steps"])
        self._load_rng_state(state["rng"])


class ActorCriticAgent(_PolicyAgent):
    """Actor-Critic: δ = r + γ(1 − done)V(s') − V(s); actor loss −mean log π(a|s)·δ
    (δ detached), critic loss mean ½δ²; one Adam with a group per network."""

    def __init__(self, obs_dim, n_actions, config, rng, obs_bounds=None) -> None:
        super().__init__(obs_dim, n_actions, config, rng, obs_bounds)
        self.value = policy_network(obs_dim, 1, list(config.net_arch), self.obs_bounds)
        self.optimizer = torch.optim.Adam([
            {"params": self.policy.parameters(), "lr": config.learning_rate},
            {"params": self.value.parameters(), "lr": config.critic_learning_rate},
        ], fused=True)

    def _update(self, obs, next_obs, action, reward, done) -> torch.Tensor:
        value_T = self.value(obs).squeeze(1)
        with torch.no_grad():
            target_T = reward + self.config.gamma * (1.0 - done) * self.value(next_obs).squeeze(1)
        delta_T = target_T - value_T
        log_probs_T = F.log_softmax(self.policy(obs), dim=1).gather(1, action.view(-1, 1))
        actor_loss = -(log_probs_T.squeeze(1) * delta_T.detach()).mean()
        critic_loss = 0.5 * delta_T.pow(2).mean()
        loss = actor_loss + critic_loss
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return loss

    def state_dict(self) -> dict[str, Any]:
        return {"policy": self.policy.state_dict(), "value": self.value.state_dict(),
                "optimizer": self.optimizer.state_dict(), "env_steps": self.env_steps,
                "rng": self._rng_state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.policy.load_state_dict(state["policy"])
        self.value.load_state_dict(state["value"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.env_steps = int(state["env_steps"])
        self._load_rng_state(state["rng"])
