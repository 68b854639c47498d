"""A replay buffer of preallocated arrays with seeded uniform sampling.

Storage is numpy (cheap single-row writes from the env loop); each array has a torch
view sharing its memory, and a batch is gathered with `index_select(..., out=...)` into
preallocated tensors, so a sample allocates nothing. Besides (s, a, r, s', discount) the
buffer can hold extra per-transition float columns (KFDQN stores the knowledge's rule
firing strengths of s and s' there, which never change while memberships are fixed).
"""

from __future__ import annotations

import numpy as np
import torch


class ReplayBuffer:
    """Ring buffer of `capacity` transitions. `discount` is γ·(1 − done): 0 where the
    target must not bootstrap (termination, or any end when truncation counts as
    terminal), γ elsewhere — stored ready-made so a target is one fused op."""

    def __init__(self, capacity: int, obs_dim: int, batch_size: int,
                 extra_dims: dict[str, int | tuple[int, type]] | None = None) -> None:
        self.capacity = capacity
        self.batch_size = batch_size
        self.pos = 0
        self.size = 0
        self._arrays: dict[str, np.ndarray] = {
            "obs": np.zeros((capacity, obs_dim), dtype=np.float32),
            "next_obs": np.zeros((capacity, obs_dim), dtype=np.float32),
            "action": np.zeros(capacity, dtype=np.int64),
            "reward": np.zeros(capacity, dtype=np.float32),
            "discount": np.zeros(capacity, dtype=np.float32),
        }
        for name, spec in (extra_dims or {}).items():
            dim, dtype = spec if isinstance(spec, tuple) else (spec, np.float32)
            self._arrays[name] = np.zeros((capacity, dim), dtype=dtype)
        self._views = {name: torch.from_numpy(array) for name, array in self._arrays.items()}
        # `obs` and `next_obs` are gathered into one [2B, D] tensor so a network can
        # evaluate both in a single call; batch["obs"] / batch["next_obs"] are its halves.
        self._obs_pair_2BD = torch.zeros((2 * batch_size, obs_dim), dtype=torch.float32)
        self._batch: dict[str, torch.Tensor] = {
            "obs": self._obs_pair_2BD[:batch_size],
            "next_obs": self._obs_pair_2BD[batch_size:],
            "obs_pair": self._obs_pair_2BD,
        }
        for name, view in self._views.items():
            if name not in self._batch:
                self._batch[name] = torch.zeros((batch_size, *view.shape[1:]), dtype=view.dtype)
        self._index_B = torch.zeros(batch_size, dtype=torch.int64)

    def __len__(self) -> int:
        return self.size

    def add(self, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray,
            discount: float, **extra: np.ndarray) -> None:
        i = self.pos
        arrays = self._arrays
        arrays["obs"][i] = obs
        arrays["next_obs"][i] = next_obs
        arrays["action"][i] = action
        arrays["reward"][i] = reward
        arrays["discount"][i] = discount
        for name, value in extra.items():
            arrays[name][i] = value
        self.pos = (i + 1) % self.capacity
        if self.size < self.capacity:
            self.size += 1

    def column(self, name: str) -> np.ndarray:
        """The stored values of one column (a view: writing to it changes the buffer)."""
        return self._arrays[name][: self.size]

    def sample(self, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        """A uniform batch (with replacement), drawn with `rng`. The returned tensors are
        reused by the next call: read them before sampling again."""
        self._index_B.numpy()[:] = rng.integers(0, self.size, size=self.batch_size)
        index_B = self._index_B
        for name, view in self._views.items():
            torch.index_select(view, 0, index_B, out=self._batch[name])
        return self._batch

    def state_dict(self) -> dict:
        return {
            "pos": self.pos,
            "size": self.size,
            "arrays": {name: torch.from_numpy(array[: self.size].copy())
                       for name, array in self._arrays.items()},
        }

    def load_state_dict(self, state: dict) -> None:
        if set(state["arrays"]) != set(self._arrays):
            raise ValueError(f"the saved replay buffer holds {sorted(state['arrays'])}, "
                             f"this agent keeps {sorted(self._arrays)}")
        self.pos = int(state["pos"])
        self.size = int(state["size"])
        for name, tensor in state["arrays"].items():
            self._arrays[name][: self.size] = tensor.numpy()
