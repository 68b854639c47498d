"""The learnable numbers of N seeds as rows of one tensor, and the ops that use them.

Every seed of a population has the same networks; seed k's parameters (its Q-network,
and for KFDQN its learning rules θ⁻) are row k of one [N, P] table (`RowParameters`).
A network's weights are views into that row (`[N, out, in]`), a forward pass over all
seeds is one batched matmul per layer (`StackedNetwork`), the backward pass gives one
[N, P] gradient, and Adam (`RowAdam`) is torch's fused kernel over the rows, each
with its own step count. Rows never mix: every op here works row by row (batched
matmuls, reductions over a row's own batch, elementwise updates), so a seed's numbers
do not depend on which other seeds share the table (tests/test_population.py checks
it on seeds in different company; docs/population.md says what that took).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import nn
from torch.optim.adam import adam as functional_adam

from kfdqn.agents.networks import DuelingQNet, ObsScale


@dataclass(frozen=True)
class Slot:
    """Where one named parameter sits in a row: columns [start, start + size)."""

    name: str
    start: int
    shape: tuple[int, ...]

    @property
    def size(self) -> int:
        size = 1
        for dim in self.shape:
            size *= dim
        return size


ALIGN = 16
"""Rows (and groups within a row) start on multiples of 16 float32 values, 64 bytes:
the fused Adam kernel then treats every row alike, wherever it sits in the table."""


class RowParameters:
    """Named tensors of N seeds packed as one [N, P] table (row k: seed k's values).

    `table_NP` is a leaf tensor; `views()` gives each named tensor as a [N, *shape]
    view of it, and `gradient(loss)` the loss's gradient as one [N, P] table. `groups`
    (lists of names; default: all in one) each start on an `ALIGN` boundary."""

    def __init__(self, rows: Sequence[dict[str, torch.Tensor]], requires_grad: bool,
                 groups: Sequence[Sequence[str]] | None = None) -> None:
        first = rows[0]
        self.slots: list[Slot] = []
        start = 0
        for group in (groups or [list(first)]):
            for name in group:
                self.slots.append(Slot(name, start, tuple(first[name].shape)))
                start += first[name].numel()
            start = -(-start // ALIGN) * ALIGN  # the next group starts aligned
        self.width = start
        with torch.no_grad():
            self.table_NP = torch.zeros((len(rows), self.width))
            for k, row in enumerate(rows):
                self.set_row(k, row)
        self.table_NP.requires_grad_(requires_grad)
        self._views: dict[str, torch.Tensor] | None = None

    @property
    def n_rows(self) -> int:
        return int(self.table_NP.shape[0])

    def views(self, table_NP: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Each named tensor as a [N, *shape] view of `table_NP` (default: the table;
        those views are made once: in-place updates of the table show through them, and
        autograd routes their gradients into the table in every graph they are used in)."""
        if table_NP is None:
            if self._views is None:
                with torch.enable_grad():  # views linked to the table, also when made
                    self._views = self.views(self.table_NP)  # under no_grad
            return self._views
        table = table_NP
        n = table.shape[0]
        return {slot.name: table[:, slot.start:slot.start + slot.size].view(n, *slot.shape)
                for slot in self.slots}

    def gradient(self, loss: torch.Tensor) -> torch.Tensor:
        """d loss / d table, [N, P]: taken at the views (the graph's leaves as far as
        the loss sees them) and laid side by side, which costs one concatenation
        instead of autograd scattering every view's gradient into a zero table."""
        views = self.views()
        grads = torch.autograd.grad(loss, [views[slot.name] for slot in self.slots],
                                    allow_unused=True)
        n = self.n_rows
        parts, end = [], 0
        for slot, grad in zip(self.slots, grads, strict=True):
            if slot.start > end:  # alignment padding: no parameter there
                parts.append(torch.zeros((n, slot.start - end)))
            parts.append(torch.zeros((n, slot.size)) if grad is None else grad.reshape(n, -1))
            end = slot.start + slot.size
        if self.width > end:
            parts.append(torch.zeros((n, self.width - end)))
        return torch.cat(parts, dim=1)

    def row(self, k: int) -> dict[str, torch.Tensor]:
        """Seed row k's tensors (copies), by name."""
        with torch.no_grad():
            values = self.table_NP[k]
            return {slot.name: values[slot.start:slot.start + slot.size]
                    .view(slot.shape).clone() for slot in self.slots}

    def set_row(self, k: int, values: dict[str, torch.Tensor]) -> None:
        """Write seed row k's tensors (by name) into the table."""
        with torch.no_grad():
            for slot in self.slots:
                self.table_NP[k, slot.start:slot.start + slot.size] = (
                    values[slot.name].reshape(-1).to(torch.float32))

    def keep_rows(self, rows: torch.Tensor) -> None:
        """Keep only `rows` (an index tensor), in that order (retired seeds leave)."""
        requires_grad = self.table_NP.requires_grad
        with torch.no_grad():
            self.table_NP = self.table_NP.index_select(0, rows).clone()
        self.table_NP.requires_grad_(requires_grad)
        self._views = None


class RowAdam:
    """Adam (torch's, fused kernel) on a [N, P] table, one step count per row, rows
    stepped only when asked.

    Each row of each column group (`groups`: ranges with their learning rate, e.g. the
    Q-network at `learning_rate` and the knowledge at `knowledge_learning_rate`) is
    handed to `torch.optim.adam.adam` as a tensor of its own, with its own step count:
    one kernel call per group steps every chosen row, and a row's numbers depend only
    on its own values (rows are aligned alike, `ALIGN`)."""

    def __init__(self, n_rows: int, width: int, groups: Sequence[tuple[int, int, float]],
                 betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8) -> None:
        self.groups = list(groups)
        self.beta1, self.beta2 = betas
        self.eps = eps
        self.exp_avg_NP = torch.zeros((n_rows, width))
        self.exp_avg_sq_NP = torch.zeros((n_rows, width))
        # One step count per group and row (the kernel counts each tensor's steps).
        self.steps_GN = torch.zeros((len(self.groups), n_rows))

    @property
    def steps_N(self) -> torch.Tensor:
        """Each row's number of Adam steps."""
        return self.steps_GN[0]

    @torch.no_grad()
    def step(self, table_NP: torch.Tensor, grad_NP: torch.Tensor, rows: Sequence[int]) -> None:
        """One Adam step of `rows`; the other rows keep their values and moments."""
        for group, (start, end, lr) in enumerate(self.groups):
            functional_adam(
                [table_NP[k, start:end] for k in rows], [grad_NP[k, start:end] for k in rows],
                [self.exp_avg_NP[k, start:end] for k in rows],
                [self.exp_avg_sq_NP[k, start:end] for k in rows], [],
                [self.steps_GN[group, k] for k in rows], fused=True, amsgrad=False,
                beta1=self.beta1, beta2=self.beta2, lr=lr, weight_decay=0.0, eps=self.eps,
                maximize=False)

    def keep_rows(self, rows: torch.Tensor) -> None:
        self.exp_avg_NP = self.exp_avg_NP.index_select(0, rows)
        self.exp_avg_sq_NP = self.exp_avg_sq_NP.index_select(0, rows)
        self.steps_GN = self.steps_GN.index_select(1, rows)


class UnsupportedNetwork(Exception):
    """The network holds a layer the stacked forward pass does not know."""


def _linear_names(prefix: str, module: nn.Linear) -> tuple[str, str]:
    if module.bias is None:
        raise UnsupportedNetwork("a linear layer without bias")
    return f"{prefix}weight", f"{prefix}bias"


def _sequence(prefix: str, modules: Sequence[nn.Module]) -> list[tuple]:
    """The ops of an MLP trunk: ("linear", weight name, bias name) and ("relu",)."""
    ops: list[tuple] = []
    for index, module in enumerate(modules):
        if type(module) is nn.Linear:
            ops.append(("linear", *_linear_names(f"{prefix}{index}.", module)))
        elif type(module) is nn.ReLU:
            ops.append(("relu",))
        else:
            raise UnsupportedNetwork(type(module).__name__)
    return ops


def network_program(net: nn.Module) -> tuple[list[tuple], dict[str, torch.Tensor]]:
    """What `StackedNetwork` runs for a Q-network of kfdqn.agents.networks: its ops in
    order, with parameter names as in `net.state_dict()`, and its constant buffers
    (the observation scaling). Raises UnsupportedNetwork for anything else."""
    ops: list[tuple] = []
    constants: dict[str, torch.Tensor] = {}
    body, prefix = net, ""
    if isinstance(net, nn.Sequential) and len(net) == 2 and isinstance(net[0], ObsScale):
        constants = {"centre_D": net[0].centre_D.clone(),
                     "inverse_half_D": net[0].inverse_half_D.clone()}
        ops.append(("scale",))
        body, prefix = net[1], "1."
    if type(body) is DuelingQNet:
        trunk = _sequence(f"{prefix}trunk.", list(body.trunk))
        ops.append(("dueling", trunk, _linear_names(f"{prefix}value.", body.value),
                    _linear_names(f"{prefix}advantage.", body.advantage)))
    elif type(body) is nn.Sequential:
        ops += _sequence(prefix, list(body))
    else:
        raise UnsupportedNetwork(type(body).__name__)
    if any(module._forward_hooks or module._forward_pre_hooks for module in net.modules()):
        raise UnsupportedNetwork("a module with hooks")
    return ops, constants


def _run_linear(x_NBI: torch.Tensor, params: dict[str, torch.Tensor], weight: str,
                bias: str) -> torch.Tensor:
    """y = x·Wᵀ + b for every seed at once: [N, B, in] × [N, in, out] + [N, 1, out].

    Without gradient (acting, the target network), a layer narrower than its input
    (the Q head: 128 → 2) is computed as yᵀ = W·xᵀ + b: the same products, but the
    batched matmul kernel is several times faster on a wide right-hand side. With
    gradient it is not: the backward pass would then hand the ReLU below a transposed
    gradient, whose strided kernel costs far more than the matmul saves (measured in
    docs/population.md). Either way each seed's slice is its own matmul."""
    weight_NOI = params[weight]
    if weight_NOI.shape[1] == 1:
        # One output (the Dueling value head): a product and a sum. A batched matmul
        # with one output column rounds differently for one seed than for several (it
        # becomes a matrix-vector product), which would make a seed's numbers depend on
        # its company; the elementwise form does not.
        return (x_NBI * weight_NOI).sum(dim=2, keepdim=True) + params[bias].unsqueeze(1)
    if weight_NOI.shape[1] < weight_NOI.shape[2] and not torch.is_grad_enabled():
        return torch.baddbmm(params[bias].unsqueeze(2), weight_NOI,
                             x_NBI.transpose(1, 2)).transpose(1, 2)
    return torch.baddbmm(params[bias].unsqueeze(1), x_NBI, weight_NOI.transpose(1, 2))


def _run_ops(x: torch.Tensor, ops: list[tuple], params: dict[str, torch.Tensor],
             constants: dict[str, torch.Tensor]) -> torch.Tensor:
    for op in ops:
        kind = op[0]
        if kind == "scale":
            x = (x - constants["centre_D"]) * constants["inverse_half_D"]
        elif kind == "linear":
            x = _run_linear(x, params, op[1], op[2])
        elif kind == "relu":
            x = torch.relu(x)
        else:  # dueling: Q = V + A − mean A over a shared trunk
            features = _run_ops(x, op[1], params, constants)
            value_NB1 = _run_linear(features, params, *op[2])
            advantage_NBA = _run_linear(features, params, *op[3])
            x = value_NB1 + advantage_NBA - advantage_NBA.mean(dim=2, keepdim=True)
    return x


class StackedNetwork:
    """One Q-network architecture evaluated for N seeds at once: parameters from a
    `RowParameters` view dict, inputs [N, B, D], outputs [N, B, A]."""

    def __init__(self, net: nn.Module) -> None:
        self.ops, self.constants = network_program(net)

    def __call__(self, params: dict[str, torch.Tensor], obs_NBD: torch.Tensor) -> torch.Tensor:
        return _run_ops(obs_NBD, self.ops, params, self.constants)
