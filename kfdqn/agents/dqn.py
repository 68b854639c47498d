"""DQN, Double DQN and Dueling DQN: one agent class, three targets/heads.

One env step is one gradient update on a replay batch once the buffer holds
`learning_starts` transitions (the paper's Algorithm 2 shape, shared with KFDQN).
Loss: ½ (Q_ω(s, a) − y)², mean over the batch, no gradient through y.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch

from kfdqn.agents.base import Agent, hard_update, obs_tensor
from kfdqn.agents.networks import q_network
from kfdqn.agents.replay import ReplayBuffer
from kfdqn.config import TrainConfig


class DQNAgent(Agent):
    """ε-greedy DQN. `double=True`: y uses Q_ω⁻(s', argmax_a Q_ω(s', a));
    `dueling=True`: the Q-network has a value/advantage head."""

    stage_name = "train"
    acting_modules = ("q_net",)

    def __init__(self, obs_dim: int, n_actions: int, config: TrainConfig,
                 rng: np.random.Generator, double: bool = False, dueling: bool = False,
                 buffer_extra_dims: dict | None = None, obs_bounds=None) -> None:
        super().__init__(rng)
        self.config = config
        self.obs_dim = obs_dim
        self.n_actions = n_actions
        self.double = double
        self.q_net = q_network(obs_dim, n_actions, list(config.net_arch), dueling,
                               obs_bounds if config.normalize_obs else None)
        self.target_net = copy.deepcopy(self.q_net)
        for p in self.target_net.parameters():
            p.requires_grad_(False)
        self.buffer = ReplayBuffer(config.buffer_size, obs_dim, config.batch_size,
                                   buffer_extra_dims)
        self.optimizer = self._make_optimizer()
        self.env_steps = 0
        self.updates = 0
        self.epsilon = config.exploration_initial_eps
        self.gamma = config.gamma
        self.episode = 0

    def _make_optimizer(self) -> torch.optim.Optimizer:
        return torch.optim.Adam(self.q_net.parameters(), lr=self.config.learning_rate, fused=True)

    # -- acting -----------------------------------------------------------------
    def begin_episode(self, episode: int) -> None:
        self.episode = episode
        c = self.config
        decay_episodes = c.exploration_fraction * c.episodes
        if decay_episodes <= 0:
            self.epsilon = c.exploration_final_eps
        else:
            progress = min(1.0, episode / decay_episodes)
            self.epsilon = c.exploration_initial_eps + progress * (
                c.exploration_final_eps - c.exploration_initial_eps)

    def act(self, obs: np.ndarray) -> int:
        if self.rng.random() < self.epsilon:
            return int(self.rng.integers(self.n_actions))
        return self.greedy_action(obs)

    def greedy_action(self, obs: np.ndarray) -> int:
        with torch.no_grad():
            return int(self.q_net(obs_tensor(obs)).argmax(dim=1))

    # -- learning ---------------------------------------------------------------
    def observe(self, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray,
                terminated: bool, truncated: bool) -> None:
        done = terminated or (truncated and self.config.terminal_on_truncation)
        self.buffer.add(obs, action, reward, next_obs, 0.0 if done else self.gamma,
                        **self._extra_columns(obs, next_obs))
        self.env_steps += 1
        if (self.buffer.size >= self.config.learning_starts
                and self.env_steps % self.config.train_freq == 0):
            self.update()

    def _extra_columns(self, obs: np.ndarray, next_obs: np.ndarray) -> dict[str, np.ndarray]:
        return {}

    def update(self) -> None:
        batch = self.buffer.sample(self.rng)
        loss = self.q_loss(batch)
        self._step(loss)
        self._loss_sum += loss.detach()
        self._loss_count += 1

    def _step(self, loss: torch.Tensor, extra_gradient=None, batch=None) -> torch.Tensor | None:
        """One optimiser step on `loss`; `extra_gradient(batch)` may add gradients of
        other parameters in the same optimiser (KFDQN's knowledge) and return its loss."""
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        extra_loss = extra_gradient(batch) if extra_gradient is not None else None
        if self.config.max_grad_norm > 0:
            torch.nn.utils.clip_grad_norm_(self.q_net.parameters(), self.config.max_grad_norm)
        self.optimizer.step()
        self.updates += 1
        if self.updates % self.config.target_update_interval == 0:
            hard_update(self.target_net, self.q_net)
        return extra_loss

    def q_loss(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        action_B1 = batch["action"].view(-1, 1)
        if self.double:
            # One call for Q_ω(s) and Q_ω(s'); the s' half only picks the argmax.
            q_pair_2BA = self.q_net(batch["obs_pair"])
            q_BA, q_next_online_BA = q_pair_2BA.split(self.config.batch_size)
            with torch.no_grad():
                best_B1 = q_next_online_BA.argmax(dim=1, keepdim=True)
                next_value_B = self.target_net(batch["next_obs"]).gather(1, best_B1).squeeze(1)
        else:
            q_BA = self.q_net(batch["obs"])
            with torch.no_grad():
                next_value_B = self.target_net(batch["next_obs"]).max(dim=1).values
        q_sa_B = q_BA.gather(1, action_B1).squeeze(1)
        with torch.no_grad():
            # r + γ(1 − done)·next_value, with γ(1 − done) stored in the buffer
            target_B = torch.addcmul(batch["reward"], batch["discount"], next_value_B)
        return 0.5 * (q_sa_B - target_B).pow(2).mean()

    # -- checkpoints --------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "q_net": self.q_net.state_dict(),
            "target_net": self.target_net.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "buffer": self.buffer.state_dict(),
            "env_steps": self.env_steps,
            "updates": self.updates,
            "rng": self._rng_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.q_net.load_state_dict(state["q_net"])
        self.target_net.load_state_dict(state["target_net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.buffer.load_state_dict(state["buffer"])
        self.env_steps = int(state["env_steps"])
        self.updates = int(state["updates"])
        self._load_rng_state(state["rng"])
