"""N replay buffers in two tables: one seed per row, one transition per slot.

Each seed keeps its own ring buffer (own position, size and sampling RNG), as a single
run's `kfdqn.agents.replay.ReplayBuffer` does; the buffers are stored side by side so
that writing a step of every seed, and gathering every seed's batch, are one indexed
copy per table: the float columns (s, s', r, γ(1 − done) and any extra float column
such as KFDQN's ζ(s)) in `floats [N, capacity, F]`, the integer ones (a, and KFDQN's
a_f(s), a_f(s')) in `ints [N, capacity, I]`. A seed's buffer converts to and from a
single run's `ReplayBuffer.state_dict()` (`seed_state`, `load_seed_state`), so a
population seed's checkpoint is a single run's checkpoint.
"""

from __future__ import annotations

import numpy as np
import torch


class StackedReplay:
    """`capacity` transitions for each of N seeds. `float_columns`/`int_columns` map a
    column name to its width, in table order; `obs`, `next_obs`, `reward`, `discount`
    and `action` are always there."""

    def __init__(self, n_rows: int, capacity: int, obs_dim: int, batch_size: int,
                 extra_float: dict[str, int] | None = None,
                 extra_int: dict[str, int] | None = None) -> None:
        self.capacity = capacity
        self.batch_size = batch_size
        self.float_columns = {"obs": obs_dim, "next_obs": obs_dim, "reward": 1, "discount": 1,
                              **(extra_float or {})}
        self.int_columns = {"action": 1, **(extra_int or {})}
        self._float_slices = _slices(self.float_columns)
        self._int_slices = _slices(self.int_columns)
        self.floats = np.zeros((n_rows, capacity, sum(self.float_columns.values())), np.float32)
        self.ints = np.zeros((n_rows, capacity, sum(self.int_columns.values())), np.int64)
        self.pos_N = np.zeros(n_rows, dtype=np.int64)
        self.size_N = np.zeros(n_rows, dtype=np.int64)

    # -- writing --------------------------------------------------------------------
    def add(self, rows: np.ndarray, floats_SF: np.ndarray, ints_SI: np.ndarray) -> None:
        """One transition for each seed row in `rows`, its columns already packed in
        table order (`pack_floats`, `pack_ints`)."""
        slots = self.pos_N[rows]
        self.floats[rows, slots] = floats_SF
        self.ints[rows, slots] = ints_SI
        self.pos_N[rows] = (slots + 1) % self.capacity
        self.size_N[rows] = np.minimum(self.size_N[rows] + 1, self.capacity)

    # -- sampling -------------------------------------------------------------------
    def sample(self, index_NB: np.ndarray) -> dict[str, torch.Tensor]:
        """The transitions at `index_NB` (row k's batch indexes row k's buffer), as
        [N, B, width] tensors by column (`reward`, `discount`, `action`: [N, B])."""
        n, batch = index_NB.shape
        flat_index = torch.from_numpy(
            (index_NB + (np.arange(n) * self.capacity)[:, None]).reshape(-1))
        floats = torch.from_numpy(self.floats.reshape(n * self.capacity, -1))
        ints = torch.from_numpy(self.ints.reshape(n * self.capacity, -1))
        floats_NBF = floats.index_select(0, flat_index).view(n, batch, -1)
        ints_NBI = ints.index_select(0, flat_index).view(n, batch, -1)
        batch_columns = {name: floats_NBF[:, :, self._float_slices[name]]
                         for name in self.float_columns}
        batch_columns.update({name: ints_NBI[:, :, self._int_slices[name]]
                              for name in self.int_columns})
        for name in ("reward", "discount", "action"):
            batch_columns[name] = batch_columns[name].squeeze(2)
        return batch_columns

    def column(self, row: int, name: str) -> np.ndarray:
        """Row `row`'s stored values of one column, [size, width] (a view)."""
        size = int(self.size_N[row])
        if name in self.float_columns:
            return self.floats[row, :size, self._float_slices[name]]
        return self.ints[row, :size, self._int_slices[name]]

    # -- one seed as a single run's buffer ------------------------------------------
    def seed_state(self, row: int) -> dict:
        """Row `row`'s buffer as `ReplayBuffer.state_dict()` writes it."""
        arrays = {}
        for name in (*self.float_columns, *self.int_columns):
            values = self.column(row, name)
            if name in ("reward", "discount", "action"):
                values = values[:, 0]
            arrays[name] = torch.from_numpy(values.copy())
        return {"pos": int(self.pos_N[row]), "size": int(self.size_N[row]), "arrays": arrays}

    def load_seed_state(self, row: int, state: dict) -> None:
        arrays = state["arrays"]
        expected = {*self.float_columns, *self.int_columns}
        if set(arrays) != expected:
            raise ValueError(f"the saved replay buffer holds {sorted(arrays)}, this agent "
                             f"keeps {sorted(expected)}")
        size = int(state["size"])
        self.pos_N[row], self.size_N[row] = int(state["pos"]), size
        for name, tensor in arrays.items():
            values = tensor.numpy().reshape(size, -1)
            if name in self.float_columns:
                self.floats[row, :size, self._float_slices[name]] = values
            else:
                self.ints[row, :size, self._int_slices[name]] = values

    def keep_rows(self, rows: np.ndarray) -> None:
        self.floats = np.ascontiguousarray(self.floats[rows])
        self.ints = np.ascontiguousarray(self.ints[rows])
        self.pos_N = self.pos_N[rows]
        self.size_N = self.size_N[rows]


def _slices(columns: dict[str, int]) -> dict[str, slice]:
    """Each column's slice of the table's last axis, in table order."""
    slices, start = {}, 0
    for name, width in columns.items():
        slices[name] = slice(start, start + width)
        start += width
    return slices
