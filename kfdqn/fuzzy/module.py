"""`FuzzyKnowledge`: the compiled rule base as a trainable `torch.nn.Module`.

    obs [B, D] -> features [B, C] -> memberships [B, S] -> leaves [B, L]
               -> circuit levels -> firing [B, R] -> zeta [B, R] -> scores [B, A]

with `zeta_k = f_k / (sum_j f_j + eps)` and `scores = zeta @ theta.T` (the paper's
`kf(s) = theta zeta(s)`). Every stage is a handful of batched ops over index tensors
built at compile time (see `kfdqn.fuzzy.spec`); the only Python loop in `forward` is
over circuit levels (1 for a file of plain AND rules, one more per nesting level).
"""

from __future__ import annotations

from dataclasses import dataclass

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
        self.rule_labels: list[str] = list(spec.rule_labels)
        self.action_names: list[str] = list(spec.action_names)
        self.input_names: list[str] = list(spec.input_names)
        self.set_names: list[tuple[str, str]] = [(s.input_name, s.name) for s in spec.sets]
        self._strict_obs_dim = obs_dim

        self.theta = nn.Parameter(torch.tensor(spec.theta_init, dtype=dtype))
        """[A, R]: the score each rule gives each action."""
        self.register_buffer("score_scale", torch.tensor(float(score_scale), dtype=dtype))
        """The temperature of `probs`: softmax(score_scale * scores)."""

        self._build_memberships(dtype)
        self._build_leaves()
        self._build_levels(dtype)
        self._obs_dim: int | None = None
        self._plain_obs = all(f.kind == "index" and not f.absolute for f in spec.features)
        if obs_dim is not None:
            self._bind(obs_dim)
        self.register_load_state_dict_post_hook(_refresh_after_load)

    # -- compile-time construction -------------------------------------------

    def _build_memberships(self, dtype: torch.dtype) -> None:
        sets = self.spec.sets
        # Columns of mu are kind-major: all gaussians, then trapezoids, then sigmoids.
        self._groups: list[tuple[str, list[int]]] = []
        for kind in _KINDS:
            members = [i for i, s in enumerate(sets) if _eval_kind(s.kind) == kind]
            if members:
                self._groups.append((kind, members))
        order = [i for _, members in self._groups for i in members]
        self._mu_column = {set_i: col for col, set_i in enumerate(order)}
        self.register_buffer(
            "_mu_to_set_order",
            torch.tensor([self._mu_column[i] for i in range(len(sets))], dtype=torch.long),
            persistent=False,
        )

        def store(name: str, values, trainable: bool = False) -> None:
            tensor = torch.tensor(values, dtype=dtype)
            if trainable and self.learn_memberships:
                setattr(self, name, nn.Parameter(tensor))
            else:
                self.register_buffer(name, tensor)

        for kind, members in self._groups:
            params = [sets[i].params for i in members]
            if kind == "gaussian":
                for _center, s in params:
                    if not s > 0:
                        raise ValueError(f"gaussian sigma must be > 0, got {s}")
                store("gaussian_center", [p[0] for p in params], trainable=True)
                store("gaussian_sigma_raw", [mf.softplus_inverse(p[1]) for p in params], True)
            elif kind == "sigmoid":
                store("sigmoid_center", [p[0] for p in params], trainable=True)
                store("sigmoid_slope", [p[1] for p in params], trainable=True)
            else:
                corners = [
                    (p[0], p[1], p[1], p[2]) if sets[i].kind == "triangle" else p
                    for i, p in zip(members, params, strict=True)
                ]
                widths = [(b - a, c - b, d - c) for a, b, c, d in corners]
                if any(w < 0 for ws in widths for w in ws):
                    raise ValueError("triangle/trapezoid breakpoints must be ordered")
                # A zero width is structural (a shoulder, a triangle's peak): it stays 0.
                self.register_buffer(
                    "trapezoid_has_width",
                    torch.tensor([[w > 0 for w in ws] for ws in widths]),
                    persistent=False,
                )
                store("trapezoid_a", [c[0] for c in corners], trainable=True)
                store(
                    "trapezoid_width_raw",
                    [[mf.softplus_inverse(w) if w > 0 else 0.0 for w in ws] for ws in widths],
                    trainable=True,
                )
        self._refresh()

    def _effective_trapezoid(self):
        width_S3 = F.softplus(self.trapezoid_width_raw) * self.trapezoid_has_width
        a_S = self.trapezoid_a
        d_S = a_S + width_S3.sum(-1)
        inv_rise_S, rise_sh_S = mf.trapezoid_side(width_S3[:, 0], self.trapezoid_has_width[:, 0])
        inv_fall_S, fall_sh_S = mf.trapezoid_side(width_S3[:, 2], self.trapezoid_has_width[:, 2])
        return a_S, inv_rise_S, rise_sh_S, d_S, inv_fall_S, fall_sh_S, width_S3

    def _refresh(self) -> None:
        """Recompute the derived membership constants from the stored parameters (only
        used when memberships are frozen; learning recomputes them every forward)."""
        if self.learn_memberships:
            return
        with torch.no_grad():
            for kind, _ in self._groups:
                if kind == "gaussian":
                    sigma = F.softplus(self.gaussian_sigma_raw)
                    self._set_const("_gaussian_nhiv", -0.5 / sigma.square())
                elif kind == "trapezoid":
                    a, inv_r, sh_r, d, inv_f, sh_f, _ = self._effective_trapezoid()
                    for name, value in (
                        ("_trap_a", a), ("_trap_inv_rise", inv_r), ("_trap_rise_sh", sh_r),
                        ("_trap_d", d), ("_trap_inv_fall", inv_f), ("_trap_fall_sh", sh_f),
                    ):
                        self._set_const(name, value)

    def _set_const(self, name: str, value: torch.Tensor) -> None:
        if name in self._buffers:
            self._buffers[name] = value.detach().clone()
        else:
            self.register_buffer(name, value.detach().clone(), persistent=False)

    def _build_leaves(self) -> None:
        leaves = self.spec.leaves
        exponents = [leaf.exponent for leaf in leaves]
        self._hedged = any(p != 1.0 for p in exponents)
        self._fractional = any(p < 1.0 for p in exponents)
        columns = [self._mu_column[leaf.set_index] for leaf in leaves]
        # Without hedges a leaf *is* a membership column: level 1 reads mu directly.
        self._leaf_column = columns
        self.register_buffer("_leaf_idx", torch.tensor(columns, dtype=torch.long), False)
        self.register_buffer(
            "_leaf_exponent", torch.tensor(exponents, dtype=torch.float64), False
        )

    def _build_levels(self, dtype: torch.dtype) -> None:
        levels = self.spec.levels
        self._level_plan: list[list[tuple[str, str, int, bool]]] = []
        self._level_mixed: list[bool] = []
        for depth, level in enumerate(levels):
            plan = []
            for op in ("prod", "max"):
                nodes = [n for n in level.nodes if n.op == op]
                if not nodes:
                    continue
                width = max(len(n.children) for n in nodes)
                idx, scale, offset = [], [], []
                for n in nodes:
                    for slot in range(width):
                        if slot < len(n.children):
                            child = n.children[slot]
                            if depth == 0 and not self._hedged:
                                child = self._leaf_column[child]
                            idx.append(child)
                            scale.append(-1.0 if n.negated[slot] else 1.0)
                            offset.append(1.0 if n.negated[slot] else 0.0)
                        else:
                            # Padding reads any column through x -> 0*x + identity.
                            idx.append(0)
                            scale.append(0.0)
                            offset.append(1.0 if op == "prod" else 0.0)
                affine = any(s != 1.0 for s in scale)
                prefix = f"_l{depth}_{op}"
                self.register_buffer(f"{prefix}_idx", torch.tensor(idx, dtype=torch.long), False)
                shape = (len(nodes), width)
                self.register_buffer(
                    f"{prefix}_scale", torch.tensor(scale, dtype=dtype).view(shape), False
                )
                self.register_buffer(
                    f"{prefix}_offset", torch.tensor(offset, dtype=dtype).view(shape), False
                )
                plan.append((prefix, op, width, affine))
            self._level_plan.append(plan)
            if depth == len(levels) - 1 and len(plan) == 2:
                # The top level is in rule order, not grouped: undo the grouping.
                prod_nodes = [i for i, n in enumerate(level.nodes) if n.op == "prod"]
                max_nodes = [i for i, n in enumerate(level.nodes) if n.op == "max"]
                position = {old: new for new, old in enumerate(prod_nodes + max_nodes)}
                perm = [position[k] for k in range(len(level.nodes))]
                self.register_buffer("_top_perm", torch.tensor(perm, dtype=torch.long), False)
                self._level_mixed.append(True)
            else:
                self._level_mixed.append(False)

        weights = self.spec.rule_weights
        negated = self.spec.root_negated
        # firing = offset + scale * top: a weight w scales, a negated root is w(1 - top).
        post_scale = [-w if neg else w for w, neg in zip(weights, negated, strict=True)]
        post_offset = [w if neg else 0.0 for w, neg in zip(weights, negated, strict=True)]
        self._post_affine = any(s != 1.0 for s in post_scale) or any(post_offset)
        self.register_buffer("_post_scale", torch.tensor(post_scale, dtype=dtype), False)
        self.register_buffer("_post_offset", torch.tensor(post_offset, dtype=dtype), False)

    def _bind(self, obs_dim: int) -> None:
        """Resolve what every input reads for observations of `obs_dim` values (negative
        indices and open slices need the length) and build the feature tables."""
        if obs_dim < self.spec.min_obs_dim:
            raise ObservationError(
                f"the observation has {obs_dim} value(s), but the rules read up to "
                f"obs[{self.spec.min_obs_dim - 1}]",
                hint=f"give an observation of at least {self.spec.min_obs_dim} values",
            )
        features = self.spec.features
        columns = [f.columns(obs_dim, n) for f, n in zip(features, self.input_names, strict=True)]
        if self._strict_obs_dim is not None and obs_dim != self._strict_obs_dim:
            raise ObservationError(
                f"the observation has {obs_dim} value(s); expected {self._strict_obs_dim}"
            )
        dtype = self.theta.dtype
        if self._plain_obs:
            input_column = [c[0] for c in columns]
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
                    self._set_const("_feat_index", value)
                else:
                    mask = torch.zeros(len(members), obs_dim, dtype=torch.bool)
                    for row, i in enumerate(members):
                        mask[row, columns[i]] = True
                    self._set_const(f"_feat_{kind}_mask", mask)
                    if kind == "mean":
                        count = mask.sum(-1).to(dtype)
                        self._set_const("_feat_mean_inv_count", 1.0 / count)
            input_column = [0] * len(features)
            for col, i in enumerate(order):
                input_column[i] = col
            absolute = [features[i].absolute for i in order]
            self._feature_abs = any(absolute)
            self._set_const("_feat_abs", torch.tensor(absolute, dtype=torch.bool))
        self._set_const("_input_column", torch.tensor(input_column, dtype=torch.long))
        for kind, members in self._groups:
            cols = [input_column[self.spec.sets[i].input_index] for i in members]
            self._set_const(f"_{kind}_x_idx", torch.tensor(cols, dtype=torch.long))
        self._obs_dim = obs_dim

    # -- evaluation ------------------------------------------------------------

    def _features(self, obs_BD: torch.Tensor) -> torch.Tensor:
        if self._plain_obs:
            return obs_BD
        parts = []
        for kind in self._feature_plan:
            if kind == "index":
                parts.append(obs_BD.index_select(1, self._feat_index))
                continue
            mask_FD = getattr(self, f"_feat_{kind}_mask")
            wide_BFD = obs_BD.unsqueeze(1)
            if kind == "min":
                parts.append(wide_BFD.masked_fill(~mask_FD, float("inf")).amin(-1))
            elif kind == "max":
                parts.append(wide_BFD.masked_fill(~mask_FD, float("-inf")).amax(-1))
            else:
                total_BF = torch.where(mask_FD, wide_BFD, 0.0).sum(-1)
                parts.append(total_BF * self._feat_mean_inv_count)
        x_BC = parts[0] if len(parts) == 1 else torch.cat(parts, dim=1)
        if self._feature_abs:
            x_BC = torch.where(self._feat_abs, x_BC.abs(), x_BC)
        return x_BC

    def _memberships(self, x_BC: torch.Tensor) -> torch.Tensor:
        """Memberships of every set, kind-major column order, [B, S]."""
        parts = []
        for kind, _ in self._groups:
            x_BS = x_BC.index_select(1, getattr(self, f"_{kind}_x_idx"))
            if kind == "gaussian":
                if self.learn_memberships:
                    sigma_S = F.softplus(self.gaussian_sigma_raw)
                    nhiv_S = -0.5 / sigma_S.square()
                else:
                    nhiv_S = self._gaussian_nhiv
                parts.append(mf.gaussian(x_BS, self.gaussian_center, nhiv_S))
            elif kind == "sigmoid":
                parts.append(mf.sigmoid(x_BS, self.sigmoid_center, self.sigmoid_slope))
            else:
                if self.learn_memberships:
                    consts = self._effective_trapezoid()[:6]
                else:
                    consts = (
                        self._trap_a, self._trap_inv_rise, self._trap_rise_sh,
                        self._trap_d, self._trap_inv_fall, self._trap_fall_sh,
                    )
                parts.append(mf.trapezoid(x_BS, *consts))
        return parts[0] if len(parts) == 1 else torch.cat(parts, dim=1)

    def _leaves(self, mu_BS: torch.Tensor) -> torch.Tensor:
        if not self._hedged:
            return mu_BS
        leaf_BL = mu_BS.index_select(1, self._leaf_idx)
        exponent_L = self._leaf_exponent.to(leaf_BL.dtype)
        if self._fractional:
            floored_BL = leaf_BL.clamp_min(_TINY).pow(exponent_L)
            return torch.where(leaf_BL > 0, floored_BL, torch.zeros_like(leaf_BL))
        return leaf_BL.pow(exponent_L)

    def _circuit(self, value_BN: torch.Tensor) -> torch.Tensor:
        batch = value_BN.shape[0]
        for depth, plan in enumerate(self._level_plan):
            outs = []
            for prefix, op, width, affine in plan:
                slots_BNK = value_BN.index_select(1, getattr(self, f"{prefix}_idx"))
                slots_BNK = slots_BNK.view(batch, -1, width)
                if affine:
                    offset_NK = getattr(self, f"{prefix}_offset")
                    scale_NK = getattr(self, f"{prefix}_scale")
                    slots_BNK = torch.addcmul(offset_NK, slots_BNK, scale_NK)
                outs.append(slots_BNK.prod(-1) if op == "prod" else slots_BNK.amax(-1))
            value_BN = outs[0] if len(outs) == 1 else torch.cat(outs, dim=1)
            if self._level_mixed[depth]:
                value_BN = value_BN.index_select(1, self._top_perm)
        return value_BN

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

    def firing(self, obs_BD: torch.Tensor) -> torch.Tensor:
        """Firing strengths `f` [B, R], rule weights included."""
        obs_BD, single = self._prepare(obs_BD)
        firing_BR = self._firing(obs_BD)
        return firing_BR[0] if single else firing_BR

    def _firing(self, obs_BD: torch.Tensor) -> torch.Tensor:
        top_BR = self._circuit(self._leaves(self._memberships(self._features(obs_BD))))
        if self._post_affine:
            top_BR = torch.addcmul(self._post_offset, top_BR, self._post_scale)
        return top_BR

    def zeta(self, obs_BD: torch.Tensor) -> torch.Tensor:
        """Normalised firing strengths `zeta` [B, R]."""
        obs_BD, single = self._prepare(obs_BD)
        zeta_BR = self._zeta(self._firing(obs_BD))
        return zeta_BR[0] if single else zeta_BR

    def _zeta(self, firing_BR: torch.Tensor) -> torch.Tensor:
        return firing_BR / (firing_BR.sum(-1, keepdim=True) + self.eps)

    def forward(self, obs_BD: torch.Tensor) -> torch.Tensor:
        """Scores [B, A] (or [A] for one observation [D])."""
        obs_BD, single = self._prepare(obs_BD)
        scores_BA = F.linear(self._zeta(self._firing(obs_BD)), self.theta)
        return scores_BA[0] if single else scores_BA

    def memberships(self, obs_BD: torch.Tensor) -> torch.Tensor:
        """Membership of every (input, set) [B, S], in `set_names` order."""
        obs_BD, single = self._prepare(obs_BD)
        mu_BS = self._memberships(self._features(obs_BD)).index_select(1, self._mu_to_set_order)
        return mu_BS[0] if single else mu_BS

    def features(self, obs_BD: torch.Tensor) -> torch.Tensor:
        """The value of every input [B, I], in `input_names` order."""
        obs_BD, single = self._prepare(obs_BD)
        x_BI = self._features(obs_BD).index_select(1, self._input_column)
        return x_BI[0] if single else x_BI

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
