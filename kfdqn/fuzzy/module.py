"""`FuzzyKnowledge`: the compiled rule base as a trainable `torch.nn.Module`.

    obs [B, D] -> features [C, B] -> memberships [S, B] -> leaves [L, B]
               -> circuit levels -> firing [R, B] -> zeta [R, B] -> scores [B, A]

with `zeta_k = f_k / (sum_j f_j + eps)` and `scores = zeta @ theta.T` (the paper's
`kf(s) = theta zeta(s)`). Every stage is a handful of batched ops over index tensors
built at compile time (see `kfdqn.fuzzy.spec`); the only Python loops in `forward` run
over circuit levels and, within a level, over groups of nodes of the same operator and
arity (a file of plain 4-condition AND rules is one level with one group).

Inside, values are node-major (`[N, B]`, batch innermost): gathering a node's inputs
then copies contiguous rows, which is what makes a 10,000-rule base cheap. Within a
level the nodes are grouped, roots first, so the rules' firing strengths come out in
"circuit order"; θ is read in that order through a fixed permutation (θ itself, and
everything the module returns, stays in the file's rule order).

Files of plain AND rules over gaussians (the paper's knowledge) skip the circuit: a
product of gaussians is `exp(M @ (k * (x - c)^2))`, one matrix product (see
`_build_log_gaussian`), and `forward` has a lookup-free fast path for them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from kfdqn.dsl import ast
from kfdqn.fuzzy import membership as mf
from kfdqn.fuzzy.spec import FuzzySpec, ObservationError

DEFAULT_EPS = 1e-12
"""The `eps` of `zeta = f / (sum f + eps)`. Small enough not to bend the weights of any
state where a rule fires at all (float32 keeps firings down to ~1e-38), large enough
that a state where nothing fires gives zeta ~ 0 (all scores ~ 0, so the greedy action
falls to the lowest index) instead of 0/0."""

_KINDS = ("gaussian", "trapezoid", "sigmoid")
"""Evaluation groups; `triangle` is evaluated as a trapezoid."""

_NORMALISE_FIRST_MAX = 1 << 16
"""Up to this many firing values (R x B), zeta is formed before the product with θ."""

_TINY = 1e-30
"""Floor under a membership raised to a fractional power (somewhat = sqrt): the value
at mu = 0 is still exactly 0, but the gradient stays finite."""


@dataclass(frozen=True)
class LearnedValues:
    """What the exporter reads back: the effective parameters of every membership
    function, keyed by (input, set) and named as in the file
    (`ast.MEMBERSHIP_PARAMS[kind]`), and every consequent score keyed by
    (action, rule label)."""

    memberships: dict[tuple[str, str], dict[str, float]]
    theta: dict[tuple[str, str], float]


@dataclass(frozen=True)
class _Group:
    """Nodes of one level sharing operator and arity: `idx` lists their inputs
    slot-major (all first inputs, then all second inputs, ...). Root groups feed the
    firing strengths; the others feed the next level."""

    op: str
    arity: int
    idx: str
    """Name of the index buffer."""
    root: bool


@dataclass(frozen=True)
class _Level:
    negated_rows: str | None
    """Name of the buffer of source rows some node reads negated (`1 - v`); those are
    appended to the source, so a negated input is just another row."""
    groups: tuple[_Group, ...]


def _refresh_after_load(module: FuzzyKnowledge, _incompatible_keys) -> None:
    # Frozen memberships keep derived constants; a loaded state must refresh them.
    module._refresh()


def _eval_kind(kind: str) -> str:
    return "trapezoid" if kind == "triangle" else kind


class FuzzyKnowledge(nn.Module):
    """A compiled `.kfr` rule base. Build it with `kfdqn.fuzzy.compile_knowledge`."""

    def __init__(
        self,
        spec: FuzzySpec,
        learn_memberships: bool = False,
        obs_dim: int | None = None,
        score_scale: float = 1.0,
        eps: float = DEFAULT_EPS,
        dtype: torch.dtype = torch.float32,
    ) -> None:
        super().__init__()
        self.spec = spec
        self.learn_memberships = learn_memberships
        self.eps = float(eps)
        # As a tensor too: adding a Python float costs a scalar-to-tensor copy per call.
        self.register_buffer("_eps", torch.tensor(self.eps, dtype=dtype), persistent=False)
        self.rule_labels: list[str] = list(spec.rule_labels)
        self.action_names: list[str] = list(spec.action_names)
        self.input_names: list[str] = list(spec.input_names)
        self.set_names: list[tuple[str, str]] = [(s.input_name, s.name) for s in spec.sets]
        self._strict_obs_dim = obs_dim
        self._obs_dim: int | None = None
        self._fast: tuple | None = None

        self.theta = nn.Parameter(torch.tensor(spec.theta_init, dtype=dtype))
        """[A, R]: the score each rule gives each action, in the file's rule order."""
        self.register_buffer("score_scale", torch.tensor(float(score_scale), dtype=dtype))
        """The temperature of `probs`: softmax(score_scale * scores)."""

        self._build_memberships(dtype)
        self._build_leaves()
        self._build_levels(dtype)
        self._build_log_gaussian(dtype)
        self._refresh()
        self._plain_obs = all(f.kind == "index" and not f.absolute for f in spec.features)
        if obs_dim is not None:
            self._bind(obs_dim)
        self._rebuild_fast()
        self.register_load_state_dict_post_hook(_refresh_after_load)

    # -- compile-time construction -------------------------------------------

    def _const(self, name: str, value: torch.Tensor) -> None:
        """Register or replace a derived constant (never part of the state dict)."""
        if name in self._buffers:
            self._buffers[name] = value
        else:
            self.register_buffer(name, value, persistent=False)

    def _build_memberships(self, dtype: torch.dtype) -> None:
        sets = self.spec.sets
        # Rows of mu are kind-major: all gaussians, then trapezoids, then sigmoids.
        self._groups: list[tuple[str, list[int]]] = []
        for kind in _KINDS:
            members = [i for i, s in enumerate(sets) if _eval_kind(s.kind) == kind]
            if members:
                self._groups.append((kind, members))
        order = [i for _, members in self._groups for i in members]
        self._mu_row = {set_i: row for row, set_i in enumerate(order)}
        self._const(
            "_mu_to_set_order",
            torch.tensor([self._mu_row[i] for i in range(len(sets))], dtype=torch.long),
        )
        for kind, members in self._groups:
            by_input = [sets[i].input_index for i in members]
            self._const(f"_{kind}_input_idx", torch.tensor(by_input, dtype=torch.long))

        def store(name: str, values) -> None:
            tensor = torch.tensor(values, dtype=dtype)
            if self.learn_memberships:
                setattr(self, name, nn.Parameter(tensor))
            else:
                self.register_buffer(name, tensor)

        for kind, members in self._groups:
            params = [sets[i].params for i in members]
            if kind == "gaussian":
                for _center, sigma in params:
                    if not sigma > 0:
                        raise ValueError(f"gaussian sigma must be > 0, got {sigma}")
                store("gaussian_center", [p[0] for p in params])
                store("gaussian_sigma_raw", [mf.softplus_inverse(p[1]) for p in params])
            elif kind == "sigmoid":
                store("sigmoid_center", [p[0] for p in params])
                store("sigmoid_slope", [p[1] for p in params])
            else:
                corners = [
                    (p[0], p[1], p[1], p[2]) if sets[i].kind == "triangle" else p
                    for i, p in zip(members, params, strict=True)
                ]
                widths = [(b - a, c - b, d - c) for a, b, c, d in corners]
                if any(w < 0 for ws in widths for w in ws):
                    raise ValueError("triangle/trapezoid breakpoints must be ordered")
                # A zero width is structural (a shoulder, a triangle's peak): it stays 0.
                self._const(
                    "trapezoid_has_width",
                    torch.tensor([[w > 0 for w in ws] for ws in widths]),
                )
                store("trapezoid_a", [c[0] for c in corners])
                store(
                    "trapezoid_width_raw",
                    [[mf.softplus_inverse(w) if w > 0 else 0.0 for w in ws] for ws in widths],
                )

    def _effective_trapezoid(self):
        width_S3 = F.softplus(self.trapezoid_width_raw) * self.trapezoid_has_width
        a_S = self.trapezoid_a
        d_S = a_S + width_S3.sum(-1)
        inv_rise_S, rise_sh_S = mf.trapezoid_side(width_S3[:, 0], self.trapezoid_has_width[:, 0])
        inv_fall_S, fall_sh_S = mf.trapezoid_side(width_S3[:, 2], self.trapezoid_has_width[:, 2])
        return a_S, inv_rise_S, rise_sh_S, d_S, inv_fall_S, fall_sh_S, width_S3

    def _membership_consts(self) -> dict[str, tuple[torch.Tensor, ...]]:
        """Per kind, the [S, 1] constants its membership function takes."""
        consts: dict[str, tuple[torch.Tensor, ...]] = {}
        for kind, _ in self._groups:
            if kind == "gaussian":
                sigma_S = F.softplus(self.gaussian_sigma_raw)
                values = (self.gaussian_center, -0.5 / sigma_S.square())
            elif kind == "sigmoid":
                values = (self.sigmoid_center, self.sigmoid_slope)
            else:
                values = self._effective_trapezoid()[:6]
            consts[kind] = tuple(v.unsqueeze(1) for v in values)
        return consts

    def _refresh(self) -> None:
        """Recompute the derived membership constants from the stored parameters (only
        used when memberships are frozen; learning recomputes them every forward)."""
        if self.learn_memberships:
            return
        with torch.no_grad():
            for kind, values in self._membership_consts().items():
                for j, value in enumerate(values):
                    self._const(f"_{kind}_c{j}", value.detach().clone())
            if self._log_gaussian:
                # exponent_k = sum_s M[k, s] * (-0.5 / sigma_s^2) * (x_s - c_s)^2
                self._const("_log_gaussian_Mk", self._log_gaussian_M * self._gaussian_c1.T)
        self._rebuild_fast()

    def _build_log_gaussian(self, dtype: torch.dtype) -> None:
        """A file of plain AND rules over gaussians (the paper's kind of knowledge) needs
        no product at all: a product of gaussians is one exponential of a weighted sum
        of squared distances, `f = exp(M @ (k * (x - c)^2))`, with `M[k, s]` the power
        of set s in rule k (1, or the hedges' exponent). One matrix product replaces the
        per-set exp, the gather and the product."""
        sets, leaves, levels = self.spec.sets, self.spec.leaves, self.spec.levels
        self._log_gaussian = (
            len(levels) == 1
            and all(s.kind == "gaussian" for s in sets)
            and all(n.rule is not None and n.op == "prod" and not any(n.negated)
                    for n in levels[0].nodes)
            and not any(self.spec.root_negated)
            and len(levels[0].nodes) * len(sets) <= 1_000_000
        )
        if not self._log_gaussian:
            return
        M = torch.zeros(self.spec.n_rules, len(sets), dtype=dtype)
        for node in levels[0].nodes:
            for child in node.children:
                leaf = leaves[child]
                M[node.rule, self._mu_row[leaf.set_index]] += leaf.exponent
        self._const("_log_gaussian_M", M)
        # Rules come out in file order on this path (weights too).
        self._rule_order_identity = True
        weights = torch.tensor(self.spec.rule_weights, dtype=dtype).unsqueeze(1)
        self._const("_post_scale", weights)
        self._const("_post_offset", torch.zeros_like(weights))

    def _build_leaves(self) -> None:
        leaves = self.spec.leaves
        exponents = [leaf.exponent for leaf in leaves]
        self._hedged = any(p != 1.0 for p in exponents)
        self._fractional = any(p < 1.0 for p in exponents)
        rows = [self._mu_row[leaf.set_index] for leaf in leaves]
        # Without hedges a leaf *is* a membership row: level 1 reads mu directly.
        self._leaf_row = rows
        self._const("_leaf_idx", torch.tensor(rows, dtype=torch.long))
        self._const(
            "_leaf_exponent", torch.tensor(exponents, dtype=self.theta.dtype).unsqueeze(1)
        )

    def _build_levels(self, dtype: torch.dtype) -> None:
        spec_levels = self.spec.levels
        n_sources = len(self.spec.leaves) if self._hedged else len(self.spec.sets)
        position_below: list[int] | None = None  # spec index -> source row, level below
        self._levels: list[_Level] = []
        circuit_rules: list[int] = []
        for depth, level in enumerate(spec_levels):
            nodes = level.nodes

            def source_row(child: int, depth: int = depth, below=position_below) -> int:
                if depth == 0:
                    return child if self._hedged else self._leaf_row[child]
                assert below is not None
                return below[child]

            # Rows read negated come after the plain source rows, in this order.
            negated_rows: list[int] = []
            negated_at: dict[int, int] = {}
            for n in nodes:
                for child, negated in zip(n.children, n.negated, strict=True):
                    row = source_row(child)
                    if negated and row not in negated_at:
                        negated_at[row] = n_sources + len(negated_rows)
                        negated_rows.append(row)
            keys = sorted({(n.rule is None, n.op, len(n.children)) for n in nodes})
            groups: list[_Group] = []
            interior_position: dict[int, int] = {}
            for g, key in enumerate(keys):
                interior, op, arity = key
                members = [i for i, n in enumerate(nodes)
                           if (n.rule is None, n.op, len(n.children)) == key]
                idx: list[int] = []
                for slot in range(arity):
                    for i in members:
                        row = source_row(nodes[i].children[slot])
                        idx.append(negated_at[row] if nodes[i].negated[slot] else row)
                for i in members:
                    if interior:
                        interior_position[i] = len(interior_position)
                    else:
                        circuit_rules.append(nodes[i].rule)  # type: ignore[arg-type]
                name = f"_l{depth}_g{g}_idx"
                self._const(name, torch.tensor(idx, dtype=torch.long))
                groups.append(_Group(op, arity, name, root=not interior))
            negated_name = None
            if negated_rows:
                negated_name = f"_l{depth}_negated"
                self._const(negated_name, torch.tensor(negated_rows, dtype=torch.long))
            self._levels.append(_Level(negated_name, tuple(groups)))
            position_below = [interior_position.get(i, -1) for i in range(len(nodes))]
            n_sources = len(interior_position)

        self._rule_order_identity = circuit_rules == list(range(len(circuit_rules)))
        self._const("_circuit_rule", torch.tensor(circuit_rules, dtype=torch.long))
        inverse = [0] * len(circuit_rules)
        for pos, k in enumerate(circuit_rules):
            inverse[k] = pos
        self._const("_rule_to_circuit", torch.tensor(inverse, dtype=torch.long))

        weights = [self.spec.rule_weights[k] for k in circuit_rules]
        negated = [self.spec.root_negated[k] for k in circuit_rules]
        # firing = offset + scale * root: a weight w scales, a negated root is w(1 - root).
        post_scale = [-w if neg else w for w, neg in zip(weights, negated, strict=True)]
        post_offset = [w if neg else 0.0 for w, neg in zip(weights, negated, strict=True)]
        self._post_affine = any(s != 1.0 for s in post_scale) or any(post_offset)
        self._const("_post_scale", torch.tensor(post_scale, dtype=dtype).unsqueeze(1))
        self._const("_post_offset", torch.tensor(post_offset, dtype=dtype).unsqueeze(1))

    def bind(self, obs_dim: int) -> None:
        """Check that observations of `obs_dim` values fit the rules (raises
        `ObservationError` otherwise) and prepare the tables for them. `forward` does
        this by itself on the first batch; call it to fail early."""
        if obs_dim != self._obs_dim:
            self._bind(obs_dim)

    def _bind(self, obs_dim: int) -> None:
        """Resolve what every input reads for observations of `obs_dim` values (negative
        indices and open slices need the length) and build the feature tables."""
        if self._strict_obs_dim is not None and obs_dim != self._strict_obs_dim:
            raise ObservationError(
                f"the observation has {obs_dim} value(s); expected {self._strict_obs_dim}"
            )
        if obs_dim < self.spec.min_obs_dim:
            raise ObservationError(
                f"the observation has {obs_dim} value(s), but the rules read up to "
                f"obs[{self.spec.min_obs_dim - 1}]",
                hint=f"give an observation of at least {self.spec.min_obs_dim} values",
            )
        features = self.spec.features
        columns = [f.columns(obs_dim, n) for f, n in zip(features, self.input_names, strict=True)]
        dtype = self.theta.dtype
        if self._plain_obs:
            input_row = [c[0] for c in columns]
        else:
            groups: dict[str, list[int]] = {"index": [], "min": [], "max": [], "mean": []}
            for i, f in enumerate(features):
                groups[f.kind].append(i)
            self._feature_plan: list[str] = []
            order: list[int] = []
            for kind, members in groups.items():
                if not members:
                    continue
                order += members
                self._feature_plan.append(kind)
                if kind == "index":
                    value = torch.tensor([columns[i][0] for i in members], dtype=torch.long)
                    self._const("_feat_index", value)
                else:
                    mask = torch.zeros(len(members), obs_dim, dtype=torch.bool)
                    for row, i in enumerate(members):
                        mask[row, columns[i]] = True
                    self._const(f"_feat_{kind}_mask", mask)
                    if kind == "mean":
                        count = mask.sum(-1).to(dtype)
                        self._const("_feat_mean_inv_count", 1.0 / count)
            input_row = [0] * len(features)
            for row, i in enumerate(order):
                input_row[i] = row
            absolute = [features[i].absolute for i in order]
            self._feature_abs = any(absolute)
            self._const("_feat_abs", torch.tensor(absolute, dtype=torch.bool).unsqueeze(1))
        self._const("_input_row", torch.tensor(input_row, dtype=torch.long))
        for kind, members in self._groups:
            rows = [input_row[self.spec.sets[i].input_index] for i in members]
            self._const(f"_{kind}_x_idx", torch.tensor(rows, dtype=torch.long))
        self._obs_dim = obs_dim
        self._rebuild_fast()

    # -- evaluation (all internal values are [rows, B]) ------------------------

    def _features(self, obs_BD: torch.Tensor) -> torch.Tensor:
        """Feature matrix [C, B]."""
        if self._plain_obs:
            return obs_BD.T
        parts = []
        for kind in self._feature_plan:
            if kind == "index":
                parts.append(obs_BD.T.index_select(0, self._feat_index))
                continue
            mask_FD = getattr(self, f"_feat_{kind}_mask")
            wide_BFD = obs_BD.unsqueeze(1)
            if kind == "min":
                parts.append(wide_BFD.masked_fill(~mask_FD, float("inf")).amin(-1).T)
            elif kind == "max":
                parts.append(wide_BFD.masked_fill(~mask_FD, float("-inf")).amax(-1).T)
            else:
                total_BF = torch.where(mask_FD, wide_BFD, 0.0).sum(-1)
                parts.append((total_BF * self._feat_mean_inv_count).T)
        x_CB = parts[0] if len(parts) == 1 else torch.cat(parts, dim=0)
        if self._feature_abs:
            x_CB = torch.where(self._feat_abs, x_CB.abs(), x_CB)
        return x_CB

    def _memberships(self, x_CB: torch.Tensor, rows: str = "x") -> torch.Tensor:
        """Memberships of every set [S, B], kind-major row order. `rows` says what
        `x_CB` holds: `x` the feature matrix, `input` one row per input."""
        consts = self._membership_consts() if self.learn_memberships else None
        parts = []
        for kind, _ in self._groups:
            x_SB = x_CB.index_select(0, getattr(self, f"_{kind}_{rows}_idx"))
            if consts is not None:
                c = consts[kind]
            elif kind == "trapezoid":
                c = tuple(getattr(self, f"_trapezoid_c{j}") for j in range(6))
            else:
                c = (getattr(self, f"_{kind}_c0"), getattr(self, f"_{kind}_c1"))
            if kind == "gaussian":
                parts.append(mf.gaussian(x_SB, *c))
            elif kind == "sigmoid":
                parts.append(mf.sigmoid(x_SB, *c))
            else:
                parts.append(mf.trapezoid(x_SB, *c))
        return parts[0] if len(parts) == 1 else torch.cat(parts, dim=0)

    def _leaves(self, mu_SB: torch.Tensor) -> torch.Tensor:
        if not self._hedged:
            return mu_SB
        leaf_LB = mu_SB.index_select(0, self._leaf_idx)
        exponent_L1 = self._leaf_exponent
        if self._fractional:
            floored_LB = leaf_LB.clamp_min(_TINY).pow(exponent_L1)
            return torch.where(leaf_LB > 0, floored_LB, torch.zeros_like(leaf_LB))
        return leaf_LB.pow(exponent_L1)

    def _circuit(self, value_NB: torch.Tensor) -> torch.Tensor:
        """Firing strengths [R, B] in circuit order (weights and root NOT included)."""
        batch = value_NB.shape[1]
        roots = []
        for level in self._levels:
            source = value_NB
            if level.negated_rows is not None:
                negated = 1.0 - value_NB.index_select(0, getattr(self, level.negated_rows))
                source = torch.cat((value_NB, negated))
            interior = []
            for group in level.groups:
                slots = source.index_select(0, getattr(self, group.idx))
                if group.arity > 1:
                    slots_KNB = slots.view(group.arity, -1, batch)
                    slots = slots_KNB.prod(0) if group.op == "prod" else slots_KNB.amax(0)
                (roots if group.root else interior).append(slots)
            if interior:
                value_NB = interior[0] if len(interior) == 1 else torch.cat(interior)
        firing_RB = roots[0] if len(roots) == 1 else torch.cat(roots)
        if self._post_affine:
            firing_RB = torch.addcmul(self._post_offset, firing_RB, self._post_scale)
        return firing_RB

    def _prepare(self, obs_BD: torch.Tensor) -> tuple[torch.Tensor, bool]:
        single = obs_BD.dim() == 1
        if single:
            obs_BD = obs_BD.unsqueeze(0)
        if obs_BD.dim() != 2:
            raise ObservationError(
                f"expected observations of shape [B, D], got {tuple(obs_BD.shape)}"
            )
        if obs_BD.shape[1] != self._obs_dim:
            self._bind(obs_BD.shape[1])
        if obs_BD.dtype != self.theta.dtype:
            obs_BD = obs_BD.to(self.theta.dtype)
        return obs_BD, single

    def _firing(self, obs_BD: torch.Tensor) -> torch.Tensor:
        return self._firing_from(self._features(obs_BD), "x")

    def _firing_from(self, x_CB: torch.Tensor, rows: str) -> torch.Tensor:
        """Firing strengths [R, B] (circuit order) from features or input values."""
        if not self._log_gaussian:
            return self._circuit(self._leaves(self._memberships(x_CB, rows)))
        x_SB = x_CB.index_select(0, getattr(self, f"_gaussian_{rows}_idx"))
        if self.learn_memberships:
            center_S1, k_S1 = self._membership_consts()["gaussian"]
            exponent_RB = self._log_gaussian_M @ ((x_SB - center_S1).square() * k_S1)
        else:
            exponent_RB = self._log_gaussian_Mk @ (x_SB - self._gaussian_c0).square()
        firing_RB = exponent_RB.exp()
        if self._post_affine:
            firing_RB = torch.addcmul(self._post_offset, firing_RB, self._post_scale)
        return firing_RB

    def _zeta(self, firing_RB: torch.Tensor) -> torch.Tensor:
        return firing_RB / (firing_RB.sum(0, keepdim=True) + self._eps)

    def _scores(self, weights_RB: torch.Tensor) -> torch.Tensor:
        theta_AR = self.theta
        if not self._rule_order_identity:
            theta_AR = theta_AR.index_select(1, self._circuit_rule)
        return F.linear(weights_RB.T, theta_AR)

    def _rebuild_fast(self) -> None:
        """Gather the constants of `forward`'s fast path (frozen AND-of-gaussians
        files), or None. Rebuilt whenever they change: binding, refresh, `.to()`."""
        self._dtype = self.theta.dtype
        self._fast = None
        self._fast_one = None
        if self._log_gaussian and not self.learn_memberships and self._obs_dim is not None:
            self._fast = (
                self._gaussian_x_idx, self._gaussian_c0, self._log_gaussian_Mk,
                self._post_scale if self._post_affine else None, self._eps,
            )
            if self._gaussian_c0.device.type == "cpu":
                post = (self._post_offset, self._post_scale) if self._post_affine else None
                self._fast_one = _ScalarFiring.build(
                    self._gaussian_x_idx, self._gaussian_c0, self._log_gaussian_Mk, post,
                    float(self._eps), self._gaussian_c0.numpy().dtype,
                ) or _TensorFiring(self._gaussian_x_idx, self._gaussian_c0,
                                   self._log_gaussian_Mk, post, self._eps)

    def _apply(self, fn, *args, **kwargs):
        module = super()._apply(fn, *args, **kwargs)
        self._rebuild_fast()  # the buffers are new tensors now
        return module

    def _normalised_scores(self, firing_RB: torch.Tensor) -> torch.Tensor:
        """`zeta @ theta.T`. A small rule base normalises the firings first: with frozen
        memberships they carry no gradient, so the division stays out of θ's autograd
        graph (a cheaper backward). A big one divides the [B, A] scores instead, far
        fewer numbers than the [R, B] firings."""
        total_1B = firing_RB.sum(0, keepdim=True) + self._eps
        if firing_RB.numel() <= _NORMALISE_FIRST_MAX:
            return self._scores(firing_RB / total_1B)
        return self._scores(firing_RB) / total_1B.T

    def forward(self, obs_BD: torch.Tensor) -> torch.Tensor:
        """Scores [B, A] (or [A] for one observation [D])."""
        fast = self._fast
        if (fast is not None and obs_BD.dim() == 2 and obs_BD.shape[1] == self._obs_dim
                and obs_BD.dtype == self._dtype):
            # The agent calls this every env step: the AND-of-gaussians evaluation of
            # `_firing_from` with its constants at hand (same ops, no lookups).
            x_idx, center_S1, Mk_RS, weight_R1, eps = fast
            firing_RB = (Mk_RS @ (obs_BD.T.index_select(0, x_idx) - center_S1).square()).exp()
            if weight_R1 is not None:
                firing_RB = firing_RB * weight_R1
            total_1B = firing_RB.sum(0, keepdim=True) + eps
            if firing_RB.numel() <= _NORMALISE_FIRST_MAX:
                return F.linear((firing_RB / total_1B).T, self.theta)
            return F.linear(firing_RB.T, self.theta) / total_1B.T
        obs_BD, single = self._prepare(obs_BD)
        scores_BA = self._normalised_scores(self._firing(obs_BD))
        return scores_BA[0] if single else scores_BA

    def _rule_order(self, values_RB: torch.Tensor, single: bool) -> torch.Tensor:
        if not self._rule_order_identity:
            values_RB = values_RB.index_select(0, self._rule_to_circuit)
        return values_RB[:, 0] if single else values_RB.T

    def firing(self, obs_BD: torch.Tensor) -> torch.Tensor:
        """Firing strengths `f` [B, R] (rule weights included), in rule order."""
        obs_BD, single = self._prepare(obs_BD)
        return self._rule_order(self._firing(obs_BD), single)

    def zeta(self, obs_BD: torch.Tensor) -> torch.Tensor:
        """Normalised firing strengths `zeta` [B, R], in rule order."""
        obs_BD, single = self._prepare(obs_BD)
        return self._rule_order(self._zeta(self._firing(obs_BD)), single)

    def zeta_one(self, obs_D: np.ndarray) -> np.ndarray:
        """`zeta` of one observation given as a numpy array [D], as numpy [R] (rule
        order): the values `zeta(obs[None])[0]` gives, to float32 rounding.

        The agent needs this every env step, where a handful of tensor calls cost more
        than the arithmetic. For a small frozen AND-of-gaussians file it is plain Python
        floats (`_ScalarFiring`, in double precision, rounded to the module's dtype at
        the end); a big one runs the batched path's kernels with fewer calls
        (`_TensorFiring`, bit for bit); anything else takes the batched path."""
        fast = self._fast_one
        if fast is None or obs_D.shape != (self._obs_dim,):
            with torch.no_grad():
                obs_1D = torch.from_numpy(np.asarray(obs_D, dtype=np.float32).reshape(1, -1))
                return self.zeta(obs_1D).numpy()[0]
        return fast(obs_D)

    def zeta_one_floats(self, obs_D: np.ndarray) -> list[float] | None:
        """ζ of one observation [D] as a list of Python floats in double precision, for a
        small frozen AND-of-gaussians file (`zeta_one` is these values rounded to the
        module's dtype); None for any other file, which takes `zeta_one`.

        For a rule base this small, the agent's per-step work (scores, argmax, the
        hybrid action) is cheaper in floats than in a handful of numpy calls."""
        fast = self._fast_one
        if not isinstance(fast, _ScalarFiring) or obs_D.shape != (self._obs_dim,):
            return None
        return fast.floats(obs_D)

    def memberships(self, obs_BD: torch.Tensor) -> torch.Tensor:
        """Membership of every (input, set) [B, S], in `set_names` order."""
        obs_BD, single = self._prepare(obs_BD)
        mu_SB = self._memberships(self._features(obs_BD)).index_select(0, self._mu_to_set_order)
        return mu_SB[:, 0] if single else mu_SB.T

    def features(self, obs_BD: torch.Tensor) -> torch.Tensor:
        """The value of every input [B, I], in `input_names` order."""
        obs_BD, single = self._prepare(obs_BD)
        x_IB = self._features(obs_BD).index_select(0, self._input_row)
        return x_IB[:, 0] if single else x_IB.T

    def scores_from_inputs(self, x_BI: torch.Tensor) -> torch.Tensor:
        """Scores [B, A] for given input values [B, I] (`input_names` order), skipping
        the observation features: what the rules say at any point of the inputs' space
        (`kfdqn plot --surface`), even where no observation lands."""
        x_IB = x_BI.to(self.theta.dtype).T
        return self._normalised_scores(self._firing_from(x_IB, "input"))

    def probs(self, obs_BD: torch.Tensor) -> torch.Tensor:
        """`softmax(score_scale * scores)` over actions."""
        return torch.softmax(self.score_scale * self(obs_BD), dim=-1)

    def greedy_action(self, obs_BD: torch.Tensor) -> torch.Tensor:
        """`argmax_a softmax(score_scale * scores)`; ties go to the lowest index."""
        return torch.argmax(self.probs(obs_BD), dim=-1)

    # -- reading learned values back -----------------------------------------

    def learned_values(self) -> LearnedValues:
        """The current effective membership parameters and θ, as plain floats."""
        out: dict[tuple[str, str], dict[str, float]] = {}
        sets = self.spec.sets
        with torch.no_grad():
            for kind, members in self._groups:
                if kind == "gaussian":
                    columns = [self.gaussian_center, F.softplus(self.gaussian_sigma_raw)]
                elif kind == "sigmoid":
                    columns = [self.sigmoid_center, self.sigmoid_slope]
                else:
                    width_S3 = self._effective_trapezoid()[6]
                    a_S = self.trapezoid_a
                    b_S = a_S + width_S3[:, 0]
                    c_S = b_S + width_S3[:, 1]
                    d_S = c_S + width_S3[:, 2]
                    columns = [a_S, b_S, c_S, d_S]
                for row, set_i in enumerate(members):
                    spec = sets[set_i]
                    values = [float(col[row]) for col in columns]
                    if spec.kind == "triangle":
                        values = [values[0], values[1], values[3]]
                    names = ast.MEMBERSHIP_PARAMS[spec.kind]
                    out[(spec.input_name, spec.name)] = dict(zip(names, values, strict=True))
            theta = self.theta.detach().cpu().tolist()
        theta_by_name = {
            (action, rule): theta[a][k]
            for a, action in enumerate(self.action_names)
            for k, rule in enumerate(self.rule_labels)
        }
        return LearnedValues(out, theta_by_name)

    def extra_repr(self) -> str:
        return (
            f"name={self.spec.name!r}, inputs={len(self.input_names)}, "
            f"sets={len(self.set_names)}, rules={len(self.rule_labels)}, "
            f"actions={len(self.action_names)}, or={self.spec.or_mode}, "
            f"learn_memberships={self.learn_memberships}"
        )


class _ScalarFiring:
    """ζ of one observation for a frozen AND-of-gaussians rule base, in plain Python.

    A rule's firing is exp(Σ_k c_k·(x_k − centre_k)²) over its antecedents (the
    log-domain product of gaussians that `_firing_from` computes as one matrix
    product), optionally `offset + scale·firing`, then normalised by the sum plus eps.
    For a few dozen terms, Python floats beat the five tensor calls of the batched path:
    10 µs against 22 µs for 64 terms (CartPole's rules). `build` returns None for bigger
    files, which take `_TensorFiring`."""

    MAX_TERMS = 96
    """Above this many (rule, antecedent) terms the tensor path is faster: measured at
    128 terms 31 µs against 27 µs, at 256 terms 56 µs against 32 µs."""

    def __init__(self, terms: list[tuple[int, float, float]], rules: list[tuple[int, ...]],
                 post: list[tuple[float, float]] | None, eps: float, dtype) -> None:
        self.terms = terms  # distinct (observation index, centre, coefficient)
        self.rules = rules  # per rule: the indices of its terms
        self.post = post  # per rule: (offset, scale), or None
        self.eps = eps
        self.dtype = dtype

    @classmethod
    def build(cls, x_idx_S: torch.Tensor, center_S1: torch.Tensor, Mk_RS: torch.Tensor,
              post: tuple[torch.Tensor, torch.Tensor] | None, eps: float,
              dtype) -> _ScalarFiring | None:
        coefficients_RS = Mk_RS.detach().numpy()
        if np.count_nonzero(coefficients_RS) > cls.MAX_TERMS:
            return None
        obs_index_S = x_idx_S.reshape(-1).tolist()
        center_S = center_S1.reshape(-1).tolist()
        # A set read by many rules with the same coefficient is one term, computed once.
        term_index: dict[tuple[int, float], int] = {}
        rules = []
        for row in coefficients_RS:
            rule = []
            for s in np.flatnonzero(row).tolist():
                rule.append(term_index.setdefault((s, float(row[s])), len(term_index)))
            rules.append(tuple(rule))
        terms = [(int(obs_index_S[s]), float(center_S[s]), k) for (s, k) in term_index]
        post_pairs = None
        if post is not None:
            post_pairs = list(zip(post[0].reshape(-1).tolist(), post[1].reshape(-1).tolist(),
                                  strict=True))
        return cls(terms, rules, post_pairs, eps, dtype)

    def floats(self, obs_D: np.ndarray) -> list[float]:
        """ζ of one observation as Python floats, in double precision (not rounded)."""
        obs = obs_D.tolist()
        exponents = [k * (obs[i] - c) ** 2 for i, c, k in self.terms]
        pick, exp = exponents.__getitem__, math.exp
        firing = [exp(sum(map(pick, rule))) for rule in self.rules]
        if self.post is not None:
            firing = [o + f * k for f, (o, k) in zip(firing, self.post, strict=True)]
        scale = 1.0 / (sum(firing) + self.eps)
        return [f * scale for f in firing]

    def __call__(self, obs_D: np.ndarray) -> np.ndarray:
        return np.array(self.floats(obs_D), dtype=self.dtype)


class _TensorFiring:
    """ζ of one observation for a big frozen AND-of-gaussians rule base: `_firing_from`'s
    fast path with fewer calls, bit for bit the batched values. The gather, subtraction
    and square are exact IEEE operations, done in numpy; the matrix product, exp, sum
    and division stay the same torch calls on the same shapes (their kernels fix the
    rounding)."""

    def __init__(self, x_idx_S: torch.Tensor, center_S1: torch.Tensor, Mk_RS: torch.Tensor,
                 post: tuple[torch.Tensor, torch.Tensor] | None, eps: torch.Tensor) -> None:
        self.x_idx_S1 = x_idx_S.numpy().reshape(-1, 1)
        self.center_S1 = center_S1.numpy()
        self.Mk_RS = Mk_RS
        self.post = post
        self.eps = eps

    def __call__(self, obs_D: np.ndarray) -> np.ndarray:
        diff_S1 = np.asarray(obs_D, dtype=self.center_S1.dtype)[self.x_idx_S1] - self.center_S1
        firing_R1 = torch.mm(self.Mk_RS, torch.from_numpy(diff_S1 * diff_S1)).exp()
        if self.post is not None:
            firing_R1 = torch.addcmul(self.post[0], firing_R1, self.post[1])
        return (firing_R1 / (firing_R1.sum(0, keepdim=True) + self.eps)).numpy()[:, 0]
