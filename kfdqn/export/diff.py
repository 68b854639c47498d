"""A semantic diff of two `.kfr` files: what the knowledge says differently, not which
characters moved (no torch here).

Rules are matched by name; a rule left over is matched to one with the very same
condition (a rename, or a name given to an unnamed rule), and the unnamed rules left
after that by their order (an unnamed rule whose condition was edited). Only what is
left is reported as added or removed. For each matched rule the report gives the score θ[a, k]
every action gets in each file (the `@` value, else the term's number, else the
action's default), the actions whose score moved, the consequents whose term changed
(the term a rule leaves to the default counts as the default term), whether the rule's
preferred action flipped, and whether its condition or weight changed. Membership sets
are matched by (input, set) and compared parameter by parameter.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Any

from kfdqn.dsl import ast
from kfdqn.dsl.analysis import bind_params
from kfdqn.dsl.semantics import default_name_of, initial_theta


@dataclass
class ScoreChange:
    action: str
    a: float | None
    b: float | None

    @property
    def delta(self) -> float | None:
        return None if self.a is None or self.b is None else self.b - self.a


@dataclass
class TermChange:
    action: str
    a: str | None
    b: str | None


@dataclass
class RuleDiff:
    rule: str
    """The rule's label in B (in A for a removed rule)."""
    status: str
    """"changed", "added" or "removed"."""
    label_a: str | None = None
    label_b: str | None = None
    scores: list[ScoreChange] = field(default_factory=list)
    terms: list[TermChange] = field(default_factory=list)
    preferred_a: str | None = None
    preferred_b: str | None = None
    condition_changed: bool = False
    weight_a: float | None = None
    weight_b: float | None = None

    @property
    def flipped(self) -> bool:
        return self.status == "changed" and self.preferred_a != self.preferred_b


@dataclass
class ParamChange:
    name: str
    a: float | None
    b: float | None


@dataclass
class SetDiff:
    input: str
    set: str
    status: str
    """"moved", "added" or "removed"."""
    kind_a: str | None = None
    kind_b: str | None = None
    params: list[ParamChange] = field(default_factory=list)


@dataclass
class KnowledgeDiff:
    a: str
    b: str
    rules: list[RuleDiff]
    sets: list[SetDiff]
    actions_added: list[str]
    actions_removed: list[str]
    unchanged_rules: int
    actions_unfavoured: list[str] = field(default_factory=list)
    """Actions some rule of A prefers and no rule of B does: after training, the mark of
    rules drifting towards the agent's most frequent action."""

    @property
    def empty(self) -> bool:
        return not (self.rules or self.sets or self.actions_added or self.actions_removed)

    def counts(self) -> dict[str, int]:
        return {
            "rules_changed": sum(r.status == "changed" for r in self.rules),
            "rules_flipped": sum(r.flipped for r in self.rules),
            "rules_added": sum(r.status == "added" for r in self.rules),
            "rules_removed": sum(r.status == "removed" for r in self.rules),
            "rules_unchanged": self.unchanged_rules,
            "scores_moved": sum(len(r.scores) for r in self.rules if r.status == "changed"),
            "terms_changed": sum(len(r.terms) for r in self.rules if r.status == "changed"),
            "sets_moved": sum(s.status == "moved" for s in self.sets),
            "sets_added": sum(s.status == "added" for s in self.sets),
            "sets_removed": sum(s.status == "removed" for s in self.sets),
        }

    def to_json(self) -> dict[str, Any]:
        rules = []
        for r in self.rules:
            entry = asdict(r)
            entry["flipped"] = r.flipped
            for score, raw in zip(r.scores, entry["scores"], strict=True):
                raw["delta"] = score.delta
            rules.append(entry)
        return {
            "a": self.a,
            "b": self.b,
            "summary": self.counts(),
            "rules": rules,
            "sets": [asdict(s) for s in self.sets],
            "actions_added": self.actions_added,
            "actions_removed": self.actions_removed,
            "actions_unfavoured": self.actions_unfavoured,
        }


# ---------------------------------------------------------------------------- computing


@dataclass
class _RuleView:
    label: str
    rule: ast.Rule
    scores: dict[str, float]
    terms: dict[str, str | None]


def _views(tree: ast.KnowledgeFile) -> list[_RuleView]:
    theta = initial_theta(tree)
    actions = sorted(tree.actions, key=lambda a: a.index)
    views = []
    for k, rule in enumerate(tree.rules):
        written = {c.action.text: c.term.text for c in rule.consequents}
        views.append(_RuleView(
            ast.rule_label(rule, k),
            rule,
            {a.name.text: theta[a.index][k] for a in actions},
            {a.name.text: written.get(a.name.text, default_name_of(tree, a)) for a in actions},
        ))
    return views


def _top_actions(view: _RuleView) -> list[str]:
    """The actions the rule scores highest, in declaration order; none when it scores
    every action the same."""
    if not view.scores or len(set(view.scores.values())) == 1:
        return []
    top = max(view.scores.values())
    return [name for name, value in view.scores.items() if value == top]


def _preferred(view: _RuleView) -> str | None:
    """The action the rule scores highest (the first declared on a tie among the top),
    or None when it scores every action the same."""
    return next(iter(_top_actions(view)), None)


def _favoured(views: list[_RuleView]) -> set[str]:
    """Actions some rule scores highest, ties included: the lint's KFR208 reading of
    "favoured", so the diff and the lint agree on which actions lost every rule."""
    return {name for view in views for name in _top_actions(view)}


def _match(a: list[_RuleView], b: list[_RuleView]) -> list[tuple[int | None, int | None]]:
    """Pairs (index in a, index in b); None on one side for a removed / added rule."""
    pairs: dict[int, int] = {}
    by_name_b = {v.rule.name.text: k for k, v in enumerate(b) if v.rule.name is not None}
    for k, view in enumerate(a):
        if view.rule.name is not None and view.rule.name.text in by_name_b:
            pairs[k] = by_name_b[view.rule.name.text]

    def left_b() -> list[int]:
        taken = set(pairs.values())
        return [k for k in range(len(b)) if k not in taken]

    # A rule renamed (or named for the first time) keeps its condition.
    for k, view in enumerate(a):
        if k not in pairs and (view.rule.name is None or view.rule.name.text not in by_name_b):
            same = [j for j in left_b() if b[j].rule.antecedent == view.rule.antecedent]
            if same:
                pairs[k] = same[0]
    # Unnamed rules whose condition changed: by their order among the unnamed left over.
    unnamed_a = [k for k, v in enumerate(a) if k not in pairs and v.rule.name is None]
    unnamed_b = [j for j in left_b() if b[j].rule.name is None]
    pairs.update(zip(unnamed_a, unnamed_b, strict=False))
    taken_b = set(pairs.values())
    out: list[tuple[int | None, int | None]] = [(k, pairs.get(k)) for k in range(len(a))]
    out += [(None, j) for j in range(len(b)) if j not in taken_b]
    return out


def _weight(rule: ast.Rule) -> float:
    return 1.0 if rule.weight is None else rule.weight.value


def _rule_diff(va: _RuleView, vb: _RuleView) -> RuleDiff | None:
    names = list(va.scores) + [n for n in vb.scores if n not in va.scores]
    scores = [
        ScoreChange(n, va.scores.get(n), vb.scores.get(n))
        for n in names
        if va.scores.get(n) != vb.scores.get(n)
    ]
    terms = [
        TermChange(n, va.terms.get(n), vb.terms.get(n))
        for n in names
        if n in va.terms and n in vb.terms and va.terms[n] != vb.terms[n]
    ]
    diff = RuleDiff(
        vb.label, "changed", va.label, vb.label, scores, terms, _preferred(va), _preferred(vb),
        va.rule.antecedent != vb.rule.antecedent, _weight(va.rule), _weight(vb.rule),
    )
    # An unnamed rule's label is its position: other rules coming and going shift it.
    renamed = va.rule.name != vb.rule.name
    if not (scores or terms or diff.condition_changed or diff.weight_a != diff.weight_b
            or renamed):
        return None
    return diff


def _sets(tree: ast.KnowledgeFile) -> dict[tuple[str, str], tuple[str, dict[str, float]]]:
    return {
        (inp.name.text, s.name.text): (s.mf.kind, bind_params(s.mf) or {})
        for inp in tree.inputs
        for s in inp.sets
    }


def _set_diffs(a: ast.KnowledgeFile, b: ast.KnowledgeFile) -> list[SetDiff]:
    sets_a, sets_b = _sets(a), _sets(b)
    out = []
    for key in list(sets_a) + [k for k in sets_b if k not in sets_a]:
        if key not in sets_b:
            out.append(SetDiff(*key, "removed", kind_a=sets_a[key][0]))
        elif key not in sets_a:
            out.append(SetDiff(*key, "added", kind_b=sets_b[key][0]))
        else:
            (kind_a, pa), (kind_b, pb) = sets_a[key], sets_b[key]
            names = list(pa) + [n for n in pb if n not in pa]
            params = [ParamChange(n, pa.get(n), pb.get(n)) for n in names if pa.get(n) != pb.get(n)]
            if params or kind_a != kind_b:
                out.append(SetDiff(*key, "moved", kind_a, kind_b, params))
    return out


def diff_trees(a: ast.KnowledgeFile, b: ast.KnowledgeFile, name_a: str = "A",
               name_b: str = "B") -> KnowledgeDiff:
    """What `b` says differently from `a` (both checked trees)."""
    views_a, views_b = _views(a), _views(b)
    rules: list[RuleDiff] = []
    unchanged = 0
    for ka, kb in _match(views_a, views_b):
        if kb is None:
            assert ka is not None
            va = views_a[ka]
            rules.append(
                RuleDiff(va.label, "removed", label_a=va.label, preferred_a=_preferred(va)))
        elif ka is None:
            vb = views_b[kb]
            rules.append(
                RuleDiff(vb.label, "added", label_b=vb.label, preferred_b=_preferred(vb)))
        else:
            diff = _rule_diff(views_a[ka], views_b[kb])
            if diff is None:
                unchanged += 1
            else:
                rules.append(diff)
    actions_a = {x.name.text for x in a.actions}
    actions_b = {x.name.text for x in b.actions}
    return KnowledgeDiff(
        name_a, name_b, rules, _set_diffs(a, b),
        sorted(actions_b - actions_a), sorted(actions_a - actions_b), unchanged,
        sorted((_favoured(views_a) - _favoured(views_b)) & actions_b),
    )


# ---------------------------------------------------------------------------- rendering


def _num(value: float | None) -> str:
    return "-" if value is None else f"{value:.6g}"


def _signed(value: float | None) -> str:
    return "" if value is None else f"  ({value:+.4g})"


def render_text(diff: KnowledgeDiff) -> str:
    lines = [f"{diff.a} -> {diff.b}"]
    for r in diff.rules:
        if r.status != "changed":
            preferred = r.preferred_a if r.status == "removed" else r.preferred_b
            lines.append(f"rule {r.rule}: {r.status}"
                         + (f" (prefers {preferred})" if preferred else ""))
            continue
        title = f"rule {r.rule}" if r.label_a == r.label_b else f"rule {r.label_a} -> {r.label_b}"
        lines.append(title + ":")
        width = max([len(s.action) for s in r.scores] + [1])
        for s in r.scores:
            lines.append(f"  {s.action:<{width}}  {_num(s.a)} -> {_num(s.b)}{_signed(s.delta)}")
        for t in r.terms:
            lines.append(f"  term of {t.action}: {t.a} -> {t.b}")
        if r.flipped:
            lines.append(f"  preferred action flipped: {r.preferred_a or 'none'} -> "
                         f"{r.preferred_b or 'none'}")
        if r.condition_changed:
            lines.append("  condition changed")
        if r.weight_a != r.weight_b:
            lines.append(f"  weight: {_num(r.weight_a)} -> {_num(r.weight_b)}")
    for s in diff.sets:
        where = f"set {s.input}.{s.set}"
        if s.status != "moved":
            lines.append(f"{where}: {s.status}")
            continue
        kind = f" ({s.kind_a} -> {s.kind_b})" if s.kind_a != s.kind_b else ""
        params = ", ".join(
            f"{p.name} {_num(p.a)} -> {_num(p.b)}"
            + ("" if p.a is None or p.b is None else f" ({p.b - p.a:+.4g})")
            for p in s.params
        )
        lines.append(f"{where} moved{kind}: {params}")
    for name in diff.actions_added:
        lines.append(f"action {name}: added")
    for name in diff.actions_removed:
        lines.append(f"action {name}: removed")
    for name in diff.actions_unfavoured:
        lines.append(f"action {name}: no rule prefers it any more")
    c = diff.counts()
    lines.append(
        f"{c['rules_changed']} rule(s) changed ({c['rules_flipped']} flipped, "
        f"{c['scores_moved']} score(s) moved, {c['terms_changed']} term(s) changed), "
        f"{c['rules_added']} added, {c['rules_removed']} removed, "
        f"{c['rules_unchanged']} unchanged; {c['sets_moved']} set(s) moved"
    )
    return "\n".join(lines) + "\n"


def render_json(diff: KnowledgeDiff) -> str:
    return json.dumps(diff.to_json(), indent=2) + "\n"
