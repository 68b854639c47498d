"""Why the knowledge picks an action in one state: per rule, each antecedent's
membership, the firing strength, the normalised weight and what it adds to each
action's score; then the scores, the probabilities and the chosen action.

The per-rule trace comes from the plain reference evaluator (it walks the tree, so it
can name every antecedent); the scores and the action come from the compiled module,
the thing that actually acts. The two agree (tests hold them to 1e-9 in float64).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch

from kfdqn.dsl import ast
from kfdqn.dsl.analysis import FLOAT32_MAX
from kfdqn.dsl.printer import format_antecedent
from kfdqn.errors import KfdqnError
from kfdqn.fuzzy.module import FuzzyKnowledge
from kfdqn.fuzzy.reference import evaluate


class BadObservationError(KfdqnError):
    """`--obs` is not a list of finite numbers of the right length."""


def parse_obs(text: str, expected_len: int | None = None, min_len: int = 1) -> list[float]:
    """`"0.1, -2,3e-2"` -> floats. Rejects non-numbers, NaN and infinities, and a
    length other than `expected_len` (when known) or below `min_len`."""
    values: list[float] = []
    parts = [p.strip() for p in text.split(",")]
    for position, part in enumerate(parts):
        try:
            value = float(part)
        except ValueError:
            raise BadObservationError(
                f"--obs value {position} is {_short(part)!r}, not a number",
                hint="give comma-separated numbers, e.g. --obs 0.01,-0.2,0.03,0.1",
            ) from None
        if not math.isfinite(value):
            raise BadObservationError(
                f"--obs value {position} is {part}; observations must be finite numbers",
                hint="replace NaN/inf with the value the env would report",
            )
        if abs(value) > FLOAT32_MAX:
            # The env reports float32, and the rules run in float32: 1e300 is +inf
            # there (and overflowed the reference evaluator's float64 square).
            raise BadObservationError(
                f"--obs value {position} is {_short(part)}, beyond float32's range "
                f"(±{FLOAT32_MAX:.4g}) in which observations are computed",
                hint="give the value the env would report",
            )
        values.append(value)
    if expected_len is not None and len(values) != expected_len:
        raise BadObservationError(
            f"--obs has {len(values)} value(s), but the env's observation has {expected_len}",
            hint=f"give exactly {expected_len} comma-separated numbers",
        )
    if len(values) < min_len:
        raise BadObservationError(
            f"--obs has {len(values)} value(s), but the rules read up to obs[{min_len - 1}]",
            hint=f"give at least {min_len} comma-separated numbers",
        )
    return values


def _short(text: str, limit: int = 24) -> str:
    """A number as typed, cut short when it is very long (a 5,000-digit value)."""
    return text if len(text) <= limit else f"{text[:limit]}… ({len(text)} characters)"


def _antecedent_text(leaf) -> str:
    words = [leaf.input, "IS"]
    if leaf.negated:
        words.append("NOT")
    words.extend(leaf.hedges)
    words.append(leaf.set)
    return " ".join(words)


def explain(tree: ast.KnowledgeFile, knowledge: FuzzyKnowledge, obs: Sequence[float]) -> dict:
    """A JSON-ready account of how `knowledge` (compiled from `tree`) scores `obs`."""
    learned = knowledge.learned_values()
    theta = knowledge.theta.detach().double().tolist()
    trace = evaluate(
        tree, list(obs), theta=theta, memberships=learned.memberships,
        eps=knowledge.eps, score_scale=float(knowledge.score_scale),
    )
    obs_D = torch.tensor(list(obs), dtype=knowledge.theta.dtype)
    with torch.no_grad():
        scores = knowledge(obs_D).tolist()
        probs = knowledge.probs(obs_D).tolist()
        action = int(knowledge.greedy_action(obs_D))

    names = knowledge.action_names
    rules: list[dict[str, Any]] = []
    for rule, source in zip(trace.rules, tree.rules, strict=True):
        rules.append({
            "rule": rule.label,
            "condition": format_antecedent(source.antecedent),
            "antecedents": [
                {
                    "text": _antecedent_text(leaf),
                    "input": leaf.input, "set": leaf.set, "hedges": list(leaf.hedges),
                    "negated": leaf.negated, "x": leaf.x,
                    "membership": leaf.membership, "value": leaf.value,
                }
                for leaf in rule.leaves
            ],
            "weight": rule.weight,
            "firing": rule.firing,
            "zeta": rule.zeta,
            "contributions": dict(rule.contributions),
        })
    return {
        "knowledge": knowledge.spec.name,
        "obs": list(obs),
        "inputs": dict(trace.inputs),
        "rules": rules,
        "scores": dict(zip(names, scores, strict=True)),
        "probs": dict(zip(names, probs, strict=True)),
        "score_scale": float(knowledge.score_scale),
        "action": {"index": action, "name": names[action]},
    }


def render_explanation(report: dict) -> str:
    """The explanation as text for a terminal."""
    lines: list[str] = []
    lines.append("inputs")
    width = max((len(n) for n in report["inputs"]), default=0)
    for name, value in report["inputs"].items():
        lines.append(f"  {name:<{width}} = {value:.6g}")
    lines.append("")
    actions = list(report["scores"])
    action_width = max(len(a) for a in actions)
    for rule in report["rules"]:
        weight = "" if rule["weight"] == 1.0 else f"  weight {rule['weight']:.4g}"
        lines.append(
            f"rule {rule['rule']}: firing {rule['firing']:.4f}  zeta {rule['zeta']:.4f}{weight}"
        )
        lines.append(f"    IF {rule['condition']}")
        text_width = max((len(a["text"]) for a in rule["antecedents"]), default=0)
        for antecedent in rule["antecedents"]:
            shown = f"mu {antecedent['membership']:.4f}"
            if antecedent["value"] != antecedent["membership"]:
                shown += f" -> {antecedent['value']:.4f}"
            lines.append(
                f"    {antecedent['text']:<{text_width}}  "
                f"({antecedent['input']} = {antecedent['x']:.4g})  {shown}"
            )
        contributions = "  ".join(
            f"{a} {c:+.4f}" for a, c in rule["contributions"].items()
        )
        lines.append(f"    adds: {contributions}")
    lines.append("")
    lines.append("scores")
    chosen = report["action"]["name"]
    for name in actions:
        mark = "  <- chosen" if name == chosen else ""
        lines.append(
            f"  {name:<{action_width}}  score {report['scores'][name]:+.4f}  "
            f"p {report['probs'][name]:.4f}{mark}"
        )
    lines.append(f"action: {chosen} ({report['action']['index']})")
    return "\n".join(lines) + "\n"
