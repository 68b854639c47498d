"""A plain-Python evaluator of a knowledge file: one observation at a time, straight
from the syntax tree, written to be obviously the language's "Meaning" section and
nothing cleverer. It is the yardstick the compiled module is tested against, and
`kfdqn explain` uses its trace to show where a score comes from.

It shares no code with the compiler beyond the tree itself and the reading of
membership parameters, so a lowering mistake in `kfdqn.fuzzy.spec` cannot hide here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from kfdqn.dsl import ast
from kfdqn.fuzzy.spec import DEFAULT_OR, membership_params

# The hedges as the language defines them (kept apart from the compiler's table).
HEDGE_EXPONENT = {"very": 2.0, "somewhat": 0.5}


def membership(kind: str, params: Sequence[float], x: float) -> float:
    """One membership function at one point, exactly as the language defines it."""
    if kind == "gaussian":
        c, sigma = params
        return math.exp(-0.5 * ((x - c) / sigma) ** 2)
    if kind == "sigmoid":
        c, slope = params
        z = -slope * (x - c)
        # 1 / (1 + e^z) without overflow for large z.
        return 1.0 / (1.0 + math.exp(z)) if z < 0 else math.exp(-z) / (1.0 + math.exp(-z))
    if kind == "triangle":
        a, b, c = params
        return membership("trapezoid", (a, b, b, c), x)
    if kind == "trapezoid":
        a, b, c, d = params
        rise = 1.0 if x >= b or a == b else (x - a) / (b - a)
        fall = 1.0 if x <= c or c == d else (d - x) / (d - c)
        return min(1.0, max(0.0, min(rise, fall)))
    raise ValueError(f"unknown membership kind {kind!r}")


def feature(expr: ast.InputExpr, obs: Sequence[float]) -> float:
    """What an input expression reads from one observation."""
    if isinstance(expr, ast.ObsIndex):
        return float(obs[expr.index])
    if isinstance(expr, ast.Abs):
        return abs(feature(expr.arg, obs))
    if isinstance(expr, ast.Feature):
        values = [float(v) for v in list(obs)[expr.arg.start : expr.arg.stop]]
        if expr.func == "min":
            return min(values)
        if expr.func == "max":
            return max(values)
        return sum(values) / len(values)
    raise ValueError(f"unknown input expression {expr!r}")


@dataclass
class LeafTrace:
    """One `INPUT IS [NOT] [HEDGE] SET` as it evaluated."""

    input: str
    set: str
    hedges: tuple[str, ...]
    negated: bool
    x: float
    membership: float
    """The set's membership of `x`, before hedges and NOT."""
    value: float
    """After hedges and NOT: what the rule's antecedent used."""


@dataclass
class RuleTrace:
    label: str
    leaves: list[LeafTrace]
    weight: float
    firing: float
    zeta: float = 0.0
    contributions: dict[str, float] = field(default_factory=dict)


@dataclass
class Evaluation:
    """The reference result for one observation."""

    inputs: dict[str, float]
    rules: list[RuleTrace]
    scores: list[float]
    probs: list[float]
    action: int
    action_names: list[str]


def initial_theta(tree: ast.KnowledgeFile, n_actions: int | None = None) -> list[list[float]]:
    """θ [A][R] as the file states it: a rule's consequent (its `@ value` if given, else
    its term's number, looked up in the action's own terms first), else the default."""
    shared = tree.output
    shared_terms = {t.name.text: t.value.value for t in shared.terms} if shared else {}
    shared_default = shared.default.text if shared and shared.default else None
    actions = {a.index: a for a in tree.actions}
    width = n_actions if n_actions is not None else max(actions) + 1
    rules = tree.rules

    def terms(action: ast.Action | None) -> tuple[dict[str, float], str | None]:
        table, default = dict(shared_terms), shared_default
        if action is not None and action.terms is not None:
            table.update({t.name.text: t.value.value for t in action.terms.terms})
            if action.terms.default is not None:
                default = action.terms.default.text
        return table, default

    theta = []
    for a in range(width):
        action = actions.get(a)
        table, default = terms(action)
        row = []
        for rule in rules:
            value = table.get(default, 0.0) if default is not None else 0.0
            for consequent in rule.consequents:
                if action is not None and consequent.action.text == action.name.text:
                    if consequent.value is not None:
                        value = consequent.value.value
                    else:
                        value = table[consequent.term.text]
            row.append(value)
        theta.append(row)
    return theta


def evaluate(
    tree: ast.KnowledgeFile,
    obs: Sequence[float],
    *,
    theta: Sequence[Sequence[float]] | None = None,
    memberships: Mapping[tuple[str, str], Mapping[str, float]] | None = None,
    n_actions: int | None = None,
    eps: float = 1e-12,
    score_scale: float = 1.0,
) -> Evaluation:
    """Evaluate the file on one observation. `theta` ([A][R]) and `memberships`
    ((input, set) -> {param: value}) override the file's numbers, e.g. with a trained
    module's `learned_values()`."""
    or_mode = DEFAULT_OR
    for option in tree.options:
        if option.name.text.lower() == "or":
            or_mode = option.value.text.lower()

    inputs = {i.name.text: i for i in tree.inputs}
    x_of = {name: feature(i.expr, obs) for name, i in inputs.items()}

    def set_params(input_name: str, set_name: str) -> tuple[str, tuple[float, ...]]:
        set_def = next(s for s in inputs[input_name].sets if s.name.text == set_name)
        kind = set_def.mf.kind
        if memberships is not None and (input_name, set_name) in memberships:
            given = memberships[(input_name, set_name)]
            return kind, tuple(given[p] for p in ast.MEMBERSHIP_PARAMS[kind])
        return kind, membership_params(set_def.mf)

    def value(node: ast.Antecedent, trace: list[LeafTrace]) -> float:
        if isinstance(node, ast.Is):
            x = x_of[node.input.text]
            mu = membership(*set_params(node.input.text, node.set.text), x)
            v = mu
            for hedge in reversed(node.hedges):  # innermost (nearest the set) first
                v = v ** HEDGE_EXPONENT[hedge]
            if node.negated:
                v = 1.0 - v
            trace.append(LeafTrace(node.input.text, node.set.text, node.hedges,
                                   node.negated, x, mu, v))
            return v
        if isinstance(node, ast.Not):
            return 1.0 - value(node.operand, trace)
        if isinstance(node, ast.And):
            out = 1.0
            for operand in node.operands:
                out *= value(operand, trace)
            return out
        if isinstance(node, ast.Or):
            values = [value(operand, trace) for operand in node.operands]
            if or_mode == "max":
                return max(values)
            out = 0.0
            for v in values:
                out = out + v - out * v
            return out
        raise ValueError(f"unknown antecedent {node!r}")

    rules = tree.rules
    traces = []
    for k, rule in enumerate(rules):
        leaves: list[LeafTrace] = []
        weight = 1.0 if rule.weight is None else rule.weight.value
        firing = weight * value(rule.antecedent, leaves)
        traces.append(RuleTrace(ast.rule_label(rule, k), leaves, weight, firing))

    total = sum(t.firing for t in traces)
    for t in traces:
        t.zeta = t.firing / (total + eps)

    if theta is None:
        theta = initial_theta(tree, n_actions)
    names = [f"action_{a}" for a in range(len(theta))]
    for action in tree.actions:
        names[action.index] = action.name.text
    scores = []
    for a, row in enumerate(theta):
        score = 0.0
        for k, t in enumerate(traces):
            t.contributions[names[a]] = row[k] * t.zeta
            score += row[k] * t.zeta
        scores.append(score)

    scaled = [score_scale * s for s in scores]
    top = max(scaled)
    exps = [math.exp(s - top) for s in scaled]
    probs = [e / sum(exps) for e in exps]
    best = max(probs)
    action = probs.index(best)  # first maximum: ties go to the lowest index
    return Evaluation(x_of, traces, scores, probs, action, names)
