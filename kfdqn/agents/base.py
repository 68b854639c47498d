"""What the training loop needs from an agent, and the pieces every agent shares."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch


class Agent:
    """One learner. The loop calls, per episode: `begin_episode`, then for every env step
    `act` and `observe`, then `end_episode` (which returns the episode's log fields).
    `state_dict`/`load_state_dict` hold *everything* that changes during training
    (networks, optimisers, buffers, counters, the agent's RNG), so a resumed run
    continues bit for bit."""

    n_actions: int

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        # Sum of the episode's losses as a 0-dim tensor: adding detached losses avoids a
        # Python float conversion (a sync point) on every update.
        self._loss_sum = torch.zeros(())
        self._loss_count = 0
        self._knowledge_loss_sum: float | torch.Tensor = 0.0
        self._knowledge_loss_count = 0

    # -- the loop's interface -------------------------------------------------
    def begin_episode(self, episode: int) -> None:
        self.episode = episode

    def act(self, obs: np.ndarray) -> int:
        raise NotImplementedError

    def observe(self, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray,
                terminated: bool, truncated: bool) -> None:
        raise NotImplementedError

    def end_episode(self) -> dict[str, Any]:
        """The episode's `stage`, `loss`, `knowledge_loss` and `m` (None where absent)."""
        return {"stage": "train", "loss": self._take_loss(), "knowledge_loss": None, "m": None}

    def greedy_action(self, obs: np.ndarray) -> int:
        """The trained agent's action without exploration (used by `kfdqn eval`)."""
        raise NotImplementedError

    def state_dict(self) -> dict[str, Any]:
        raise NotImplementedError

    def load_state_dict(self, state: dict[str, Any]) -> None:
        raise NotImplementedError

    acting_modules: tuple[str, ...] = ()
    """The modules `greedy_action` uses; `load_acting_state` restores only these."""

    def load_acting_state(self, state: dict[str, Any]) -> None:
        """Restore only what acting needs (for `kfdqn eval`): no optimiser, no buffer."""
        for name in self.acting_modules:
            getattr(self, name).load_state_dict(state[name])

    # -- helpers ----------------------------------------------------------------
    def _take_loss(self) -> float | None:
        if self._loss_count == 0:
            return None
        value = float(self._loss_sum) / self._loss_count
        self._loss_sum.zero_()
        self._loss_count = 0
        return value

    def _take_knowledge_loss(self) -> float | None:
        if self._knowledge_loss_count == 0:
            return None
        value = float(self._knowledge_loss_sum) / self._knowledge_loss_count
        self._knowledge_loss_sum = 0.0
        self._knowledge_loss_count = 0
        return value

    def _rng_state(self) -> dict[str, Any]:
        return self.rng.bit_generator.state

    def _load_rng_state(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state


def obs_tensor(obs: np.ndarray) -> torch.Tensor:
    """A single observation as a [1, D] float32 tensor (a view when already float32)."""
    return torch.from_numpy(np.asarray(obs, dtype=np.float32).reshape(1, -1))


def finite_or_none(value: float | None) -> bool:
    return value is None or math.isfinite(value)


def hard_update(target: torch.nn.Module, source: torch.nn.Module) -> None:
    """target ← source, parameter by parameter, in place."""
    with torch.no_grad():
        for target_p, source_p in zip(target.parameters(), source.parameters(), strict=True):
            target_p.copy_(source_p)
        for target_b, source_b in zip(target.buffers(), source.buffers(), strict=True):
            target_b.copy_(source_b)
