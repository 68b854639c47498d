"""Lower a checked `.kfr` syntax tree into flat index tables (no torch here).

The compiled module (`kfdqn.fuzzy.module`) evaluates a whole rule base with a fixed,
short sequence of batched tensor ops. This module does the thinking that makes that
possible, once, at compile time:

* every input becomes a *feature* (`obs[i]`, `min/max/mean(obs[a:b])`, `abs(...)`);
* every `(input, set)` pair becomes one membership column, grouped by kind;
* every distinct `(set, hedge exponent)` pair a rule reads becomes one *leaf*;
* each antecedent tree is lowered to a layered circuit. A node at level `l` reads only
  level `l - 1` (deeper children are passed up through identity nodes), so evaluating
  the circuit is a few gathers + products (or maxes) per level, whatever the rules
  look like. A rule's root may sit at any level; plain AND rules all sit at level 1.
  Negation never needs a node of its own: it rides on the edge into the parent as the
  affine map `x -> 1 - x`, and the probabilistic-sum OR is lowered by De Morgan to
  `1 - prod(1 - x_i)`, i.e. an AND with every edge negated and a negated output edge.
  Rule weights and a negated root become an affine map on the roots' outputs.

The lowering is pure Python over small lists; the tables it produces are turned into
tensors by `FuzzyKnowledge`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from kfdqn.dsl import ast
from kfdqn.dsl.semantics import default_of as default_score
from kfdqn.dsl.semantics import terms_of as visible_terms
from kfdqn.errors import KfdqnError

OrMode = Literal["probsum", "max"]

DEFAULT_OR: OrMode = "probsum"
"""OR when a file says nothing: the probabilistic sum `a + b - ab`. It is the dual of
the product AND (so De Morgan's laws hold exactly) and smooth everywhere, which matters
when membership parameters are learned."""

OR_SPELLINGS: tuple[OrMode, ...] = ("probsum", "max")
"""Accepted values of `option or = ...` (case-insensitive): the same ones lint accepts
(kfdqn.dsl.analysis.OPTIONS), so a file that lints clean always compiles."""

HEDGE_EXPONENT: dict[str, float] = {"very": 2.0, "somewhat": 0.5}
"""Hedges are powers of the membership: very = mu^2, somewhat = sqrt(mu). A chain of
hedges multiplies its exponents."""


class KnowledgeCompileError(KfdqnError):
    """The rule file cannot be turned into a knowledge module (e.g. it names an action
    beyond the env's action count, or an unknown option value)."""


class ObservationError(KfdqnError):
    """An observation does not fit the rule file (too short, or an index beyond it)."""


# ---------------------------------------------------------------------------
# Tables


@dataclass(frozen=True)
class FeatureSpec:
    """What one input reads. `kind` is `index` (with `index`) or a slice reduction
    (`min`/`max`/`mean` over `start:stop`); `absolute` wraps it in `abs`."""

    kind: Literal["index", "min", "max", "mean"]
    index: int | None = None
    start: int | None = None
    stop: int | None = None
    absolute: bool = False

    def columns(self, obs_dim: int, input_name: str) -> list[int]:
        """The observation columns this feature reads, for an observation of
        `obs_dim` values; raises `ObservationError` when they do not exist."""
        if self.kind == "index":
            assert self.index is not None
            i = self.index + obs_dim if self.index < 0 else self.index
            if not 0 <= i < obs_dim:
                raise ObservationError(
                    f"input '{input_name}' reads obs[{self.index}], but the observation "
                    f"has {obs_dim} value(s)",
                    hint=f"use an index between 0 and {obs_dim - 1}",
                )
            return [i]
        for bound in (self.start, self.stop):
            if bound is not None and not -obs_dim <= bound <= obs_dim:
                raise ObservationError(
                    f"input '{input_name}' reads obs[{_fmt(self.start)}:{_fmt(self.stop)}],"
                    f" but the observation has {obs_dim} value(s)",
                    hint=f"slice bounds must lie between {-obs_dim} and {obs_dim}",
                )
        cols = list(range(obs_dim))[slice(self.start, self.stop)]
        if not cols:
            raise ObservationError(
                f"input '{input_name}' reduces the empty slice "
                f"obs[{_fmt(self.start)}:{_fmt(self.stop)}] of a {obs_dim}-value observation",
                hint="give a slice that holds at least one value",
            )
        return cols

    def min_obs_dim(self) -> int:
        """The smallest observation length for which every non-negative index or bound
        of this feature exists (negative ones are checked when the length is known)."""
        if self.kind == "index":
            assert self.index is not None
            return self.index + 1 if self.index >= 0 else -self.index
        need = 1
        for bound in (self.start, self.stop):
            if bound is not None:
                need = max(need, bound if bound >= 0 else -bound)
        if self.start is not None and self.start >= 0:
            need = max(need, self.start + 1)
        return need


def _fmt(bound: int | None) -> str:
    return "" if bound is None else str(bound)


@dataclass(frozen=True)
class SetSpec:
    """One membership column: `input_index` into the inputs, the function's `kind` as
    written and its parameters in `ast.MEMBERSHIP_PARAMS[kind]` order."""

    input_index: int
    input_name: str
    name: str
    kind: ast.MembershipKind
    params: tuple[float, ...]


@dataclass(frozen=True)
class LeafSpec:
    """A membership as a rule reads it: `set_index` raised to `exponent` (hedges)."""

    set_index: int
    exponent: float


@dataclass
class NodeSpec:
    """One circuit node: `op` over its child slots. Each slot reads value `child` of the
    level below through `x -> offset + scale * x` (identity 1/0, negation -1/1)."""

    op: Literal["prod", "max"]
    children: list[int] = field(default_factory=list)
    negated: list[bool] = field(default_factory=list)
    rule: int | None = None
    """The rule whose antecedent this node is (its root), if any."""


@dataclass
class LevelSpec:
    """Level `l` of the circuit: its nodes, each reading level `l - 1` (the leaves for
    `l = 1`)."""

    nodes: list[NodeSpec] = field(default_factory=list)


@dataclass
class FuzzySpec:
    """Everything `FuzzyKnowledge` needs, as plain Python values."""

    name: str
    input_names: list[str]
    input_ranges: list[tuple[float, float]]
    features: list[FeatureSpec]
    sets: list[SetSpec]
    leaves: list[LeafSpec]
    levels: list[LevelSpec]
    root_negated: list[bool]
    rule_weights: list[float]
    rule_labels: list[str]
    action_names: list[str]
    theta_init: list[list[float]]
    """[A][R]: the score rule k gives action a before any learning."""
    or_mode: OrMode
    min_obs_dim: int
    env_id: str | None = None

    @property
    def n_rules(self) -> int:
        return len(self.rule_labels)

    @property
    def n_actions(self) -> int:
        return len(self.action_names)


# ---------------------------------------------------------------------------
# Lowering


def _feature_of(expr: ast.InputExpr, absolute: bool = False) -> FeatureSpec:
    if isinstance(expr, ast.Abs):
        # abs(abs(x)) == abs(x): nested abs collapses to one flag.
        return _feature_of(expr.arg, absolute=True)
    if isinstance(expr, ast.ObsIndex):
        return FeatureSpec("index", index=expr.index, absolute=absolute)
    if isinstance(expr, ast.Feature):
        return FeatureSpec(
            expr.func, start=expr.arg.start, stop=expr.arg.stop, absolute=absolute
        )
    raise KnowledgeCompileError(f"unsupported input expression {expr!r}")


def membership_params(mf: ast.MembershipFn) -> tuple[float, ...]:
    """The parameters of `mf` in positional order, whether written positionally or
    by keyword."""
    names = ast.MEMBERSHIP_PARAMS[mf.kind]
    values: dict[str, float] = {}
    position = 0
    for param in mf.params:
        if param.name is not None:
            values[param.name.text] = param.value.value
        else:
            values[names[position]] = param.value.value
            position += 1
    missing = [n for n in names if n not in values]
    if missing or len(values) != len(names):
        raise KnowledgeCompileError(
            f"{mf.kind}(...) needs the parameters {', '.join(names)}"
        )
    return tuple(values[n] for n in names)


def _or_mode(tree: ast.KnowledgeFile) -> OrMode:
    mode: OrMode = DEFAULT_OR
    for option in tree.options:
        if option.name.text.lower() == "or":
            spelled = option.value.text.lower()
            if spelled not in OR_SPELLINGS:
                raise KnowledgeCompileError(
                    f"unknown value '{option.value.text}' for option or",
                    hint="use 'option or = probsum' or 'option or = max'",
                )
            mode = spelled  # type: ignore[assignment]
    return mode


@dataclass
class _Edge:
    """A value at `level` (0 = leaves), position `index` there, possibly negated."""

    level: int
    index: int
    negated: bool = False


class _Lowerer:
    def __init__(self, set_index: dict[tuple[str, str], int], or_mode: OrMode) -> None:
        self.set_index = set_index
        self.or_mode = or_mode
        self.leaves: list[LeafSpec] = []
        self.leaf_ids: dict[tuple[int, float], int] = {}
        self.levels: list[LevelSpec] = []
        self.lift_cache: dict[tuple[int, int, bool], _Edge] = {}

    def leaf(self, is_: ast.Is) -> _Edge:
        key = (is_.input.text, is_.set.text)
        if key not in self.set_index:
            raise KnowledgeCompileError(
                f"rule reads '{is_.input.text} IS {is_.set.text}', which is not declared"
            )
        exponent = 1.0
        for hedge in is_.hedges:
            exponent *= HEDGE_EXPONENT[hedge]
        leaf_key = (self.set_index[key], exponent)
        if leaf_key not in self.leaf_ids:
            self.leaf_ids[leaf_key] = len(self.leaves)
            self.leaves.append(LeafSpec(*leaf_key))
        return _Edge(0, self.leaf_ids[leaf_key], is_.negated)

    def node(self, op: Literal["prod", "max"], children: list[_Edge]) -> _Edge:
        level = 1 + max(c.level for c in children)
        lifted = [self.lift(c, level - 1) for c in children]
        while len(self.levels) < level:
            self.levels.append(LevelSpec())
        nodes = self.levels[level - 1].nodes
        nodes.append(
            NodeSpec(op, [c.index for c in lifted], [c.negated for c in lifted])
        )
        return _Edge(level, len(nodes) - 1)

    def lift(self, edge: _Edge, level: int) -> _Edge:
        """Pass `edge` up to `level` through (shared) identity nodes."""
        while edge.level < level:
            key = (edge.level, edge.index, edge.negated)
            if key not in self.lift_cache:
                while len(self.levels) <= edge.level:
                    self.levels.append(LevelSpec())
                nodes = self.levels[edge.level].nodes
                nodes.append(NodeSpec("prod", [edge.index], [edge.negated]))
                self.lift_cache[key] = _Edge(edge.level + 1, len(nodes) - 1)
            edge = self.lift_cache[key]
        return edge

    def lower(self, ante: ast.Antecedent, negate: bool = False) -> _Edge:
        if isinstance(ante, ast.Is):
            edge = self.leaf(ante)
            return _Edge(edge.level, edge.index, edge.negated != negate)
        if isinstance(ante, ast.Not):
            return self.lower(ante.operand, not negate)
        if isinstance(ante, ast.And):
            children = [self.lower(op) for op in _flatten(ante, ast.And)]
            edge = self.node("prod", children)
            return _Edge(edge.level, edge.index, negate)
        if isinstance(ante, ast.Or):
            children = [self.lower(op) for op in _flatten(ante, ast.Or)]
            if self.or_mode == "max":
                edge = self.node("max", children)
                return _Edge(edge.level, edge.index, negate)
            # a OR b = 1 - (1 - a)(1 - b): a product of negated edges, negated.
            for child in children:
                child.negated = not child.negated
            edge = self.node("prod", children)
            return _Edge(edge.level, edge.index, not negate)
        raise KnowledgeCompileError(f"unsupported antecedent {ante!r}")


def _flatten(node: ast.And | ast.Or, kind: type) -> list[ast.Antecedent]:
    """Operands of nested same-kind nodes (A AND (B AND C)) as one list: product, max
    and probabilistic sum are associative."""
    out: list[ast.Antecedent] = []
    for operand in node.operands:
        if isinstance(operand, kind):
            out.extend(_flatten(operand, kind))
        else:
            out.append(operand)
    return out


def _finish_levels(lowerer: _Lowerer, roots: list[_Edge]) -> list[bool]:
    """Mark each rule's root node (`NodeSpec.rule`); a rule whose antecedent is one
    condition gets an identity node of its own at level 1, so every root is a node.
    Returns, per rule, whether its root's output is negated."""
    root_negated: list[bool] = []
    for k, root in enumerate(roots):
        if root.level == 0:
            while not lowerer.levels:
                lowerer.levels.append(LevelSpec())
            nodes = lowerer.levels[0].nodes
            nodes.append(NodeSpec("prod", [root.index], [root.negated], rule=k))
            root_negated.append(False)
        else:
            lowerer.levels[root.level - 1].nodes[root.index].rule = k
            root_negated.append(root.negated)
    return root_negated


def _theta_init(
    tree: ast.KnowledgeFile, action_names: list[str], rules: tuple[ast.Rule, ...]
) -> list[list[float]]:
    # The default is a term *name* (the action's own `default`, else the shared one),
    # read in the action's own terms: `default small` gives an action that redefines
    # `small` its own number (kfdqn.dsl.semantics, which the checks and the exporter
    # use too).
    shared_default = default_score(tree, None)
    terms_of = {a.name.text: visible_terms(tree, a) for a in tree.actions}
    default_of = {a.name.text: _or_zero(default_score(tree, a)) for a in tree.actions}

    theta = [
        [default_of.get(name, 0.0 if shared_default is None else shared_default)]
        * len(rules)
        for name in action_names
    ]
    row_of = {a.name.text: a.index for a in tree.actions}
    for k, rule in enumerate(rules):
        for consequent in rule.consequents:
            action = consequent.action.text
            if action not in row_of:
                raise KnowledgeCompileError(
                    f"rule {ast.rule_label(rule, k)} names the undeclared action '{action}'"
                )
            if consequent.value is not None:
                value = consequent.value.value
            elif consequent.term.text in terms_of[action]:
                value = terms_of[action][consequent.term.text]
            else:
                raise KnowledgeCompileError(
                    f"rule {ast.rule_label(rule, k)} gives '{action}' the undeclared "
                    f"term '{consequent.term.text}'"
                )
            theta[row_of[action]][k] = value
    return theta


def _or_zero(value: float | None) -> float:
    return 0.0 if value is None else value


def lower_knowledge(tree: ast.KnowledgeFile, n_actions: int | None = None) -> FuzzySpec:
    """Turn a checked tree into the tables of its knowledge module. `n_actions` (the
    env's action count) widens the action axis beyond the declared actions; an action
    index at or beyond it is an error."""
    declared = tree.actions
    if not declared:
        raise KnowledgeCompileError("the rule file declares no action")
    highest = max(a.index for a in declared)
    if n_actions is None:
        n_actions = highest + 1
    for action in declared:
        if not 0 <= action.index < n_actions:
            raise KnowledgeCompileError(
                f"action '{action.name.text}' = {action.index}, but the env has "
                f"{n_actions} action(s)",
                hint=f"use an action index between 0 and {n_actions - 1}",
            )
    action_names = [f"action_{i}" for i in range(n_actions)]
    for action in declared:
        action_names[action.index] = action.name.text

    inputs = tree.inputs
    features = [_feature_of(i.expr) for i in inputs]
    sets: list[SetSpec] = []
    set_index: dict[tuple[str, str], int] = {}
    for i, inp in enumerate(inputs):
        for set_def in inp.sets:
            set_index[(inp.name.text, set_def.name.text)] = len(sets)
            sets.append(
                SetSpec(
                    i, inp.name.text, set_def.name.text, set_def.mf.kind,
                    membership_params(set_def.mf),
                )
            )

    rules = tree.rules
    if not rules:
        raise KnowledgeCompileError("the rule file has no rule")
    lowerer = _Lowerer(set_index, _or_mode(tree))
    roots = [lowerer.lower(rule.antecedent) for rule in rules]
    root_negated = _finish_levels(lowerer, roots)

    header = tree.header
    return FuzzySpec(
        name=header.name.text if header else "knowledge",
        input_names=[i.name.text for i in inputs],
        input_ranges=[(i.lo.value, i.hi.value) for i in inputs],
        features=features,
        sets=sets,
        leaves=lowerer.leaves,
        levels=lowerer.levels,
        root_negated=root_negated,
        rule_weights=[1.0 if r.weight is None else r.weight.value for r in rules],
        rule_labels=[ast.rule_label(r, k) for k, r in enumerate(rules)],
        action_names=action_names,
        theta_init=_theta_init(tree, action_names, rules),
        or_mode=lowerer.or_mode,
        min_obs_dim=max([1] + [f.min_obs_dim() for f in features]),
        env_id=header.env.text if header and header.env else None,
    )
