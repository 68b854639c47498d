"""Which spans of the original text change, given the learned values (no torch here).

A value is rewritten only when the learned module holds something other than what the
original file compiles to (`baseline`, compared exactly): an untrained module gives no
patch at all, so its export is the input file byte for byte.

* A consequent the rule writes, `a IS t [@ v]`: its term becomes the nearest declared
  term of action `a` and `@ v` the exact learned value (dropped when the value *is* that
  term's number).
* An action the rule leaves to the default whose θ moved: ` AND a IS t @ v` is appended
  after the rule's last consequent, spelled in the rule's own keyword case.
* An env action the file does not declare whose scores moved: `action action_i = i` is
  declared after the last action (the name the module gives it), then as above.
* A membership set whose parameters moved: the changed numbers are rewritten in place
  and the set is marked `learned` (once).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

from kfdqn.dsl import ast
from kfdqn.dsl.semantics import default_name_of, terms_of
from kfdqn.export.numbers import format_float32, nearest_term, to_float32
from kfdqn.export.patch import Patch


class LearnedLike(Protocol):
    """What the plan reads (`kfdqn.fuzzy.module.LearnedValues` has this shape):
    `theta[(action, rule label)]` and `memberships[(input, set)][param]`."""

    theta: Mapping[tuple[str, str], float]
    memberships: Mapping[tuple[str, str], Mapping[str, float]]


@dataclass
class ExportPlan:
    patches: list[Patch] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    """Learned values the file cannot hold, for the user to read."""
    changed_consequents: int = 0
    added_consequents: int = 0
    changed_sets: int = 0
    declared_actions: int = 0


def action_terms(tree: ast.KnowledgeFile, action: ast.Action) -> dict[str, float]:
    """The terms an exported consequent of `action` may use: its own terms when it
    declares some, else the shared output terms."""
    if action.terms is not None and action.terms.terms:
        return {t.name.text: t.value.value for t in action.terms.terms}
    return terms_of(tree, action)


def _keyword_case(text: str, consequent: ast.Consequent) -> tuple[str, str]:
    """("IS", "AND") or ("is", "and") as the rule spells its `IS`."""
    written = text[consequent.action.span.end:consequent.term.span.start].strip()
    return ("is", "and") if written.islower() else ("IS", "AND")


def _learned_text(
    value: float, terms: Mapping[str, float], prefer: str | None
) -> tuple[str, str | None]:
    """(nearest term, value text or None when the value is exactly that term's number)."""
    term = nearest_term(terms, value, prefer)
    assert term is not None
    exact = to_float32(terms[term]) == value
    return term, None if exact else format_float32(value)


MembershipTexts = Mapping[tuple[str, str], Mapping[str, str]]
"""Texts to write for some parameters, by (input, set) and parameter name."""


def plan_export(
    tree: ast.KnowledgeFile,
    text: str,
    learned: LearnedLike,
    baseline: LearnedLike,
    membership_texts: MembershipTexts | None = None,
) -> ExportPlan:
    """The patches that write `learned` into `text` (whose tree is `tree`).
    `membership_texts` replaces the float32 text of the parameters it names (see
    `kfdqn.export.refine`)."""
    plan = ExportPlan()
    _plan_rules(tree, text, learned, baseline, plan)
    _plan_memberships(tree, learned, baseline, membership_texts or {}, plan)
    return plan


def _declare_moved_actions(tree, text, learned, baseline, plan: ExportPlan) -> list[ast.Action]:
    """Env actions the file does not declare (the module names them `action_i`) whose
    scores moved: declare them after the last declared action's line, so that the file
    can hold their scores too. Returns the declarations."""
    declared_names = {a.name.text for a in tree.actions}
    moved = sorted(
        {action for (action, label), value in learned.theta.items()
         if action not in declared_names and value != baseline.theta[(action, label)]},
        key=lambda name: int(name.rsplit("_", 1)[1]),
    )
    if not moved:
        return []
    taken = {n.text for n in _names(tree)}
    if not terms_of(tree, None) or taken & set(moved):
        plan.notes.append(
            f"the learned scores of the undeclared action(s) {', '.join(moved)} moved; the "
            "file cannot hold them (no shared output terms, or the name is taken): declare "
            "the action(s) by hand to keep them")
        return []
    last = max(tree.actions, key=lambda a: a.span.end)
    keyword = text[last.span.start:last.span.start + len("action")]
    newline = "\r\n" if "\r\n" in text else "\n"
    line_end = text.find("\n", last.span.end)
    lines = [f"{keyword} {name} = {name.rsplit('_', 1)[1]}" for name in moved]
    if line_end < 0:  # the last action sits on the file's last line, with no newline
        plan.patches.append(Patch(len(text), len(text), newline + newline.join(lines)))
    else:
        plan.patches.append(Patch(line_end + 1, line_end + 1,
                                  "".join(line + newline for line in lines)))
    plan.declared_actions += len(moved)
    return [ast.Action(ast.Name(name), int(name.rsplit("_", 1)[1])) for name in moved]


def _names(tree: ast.KnowledgeFile):
    for inp in tree.inputs:
        yield inp.name
    for action in tree.actions:
        yield action.name
    for block in [tree.output] + [a.terms for a in tree.actions]:
        if block is not None:
            yield from (t.name for t in block.terms)
    yield from (r.name for r in tree.rules if r.name is not None)


def _plan_rules(tree, text, learned, baseline, plan: ExportPlan) -> None:
    new_actions = _declare_moved_actions(tree, text, learned, baseline, plan)
    declared = sorted([*tree.actions, *new_actions], key=lambda a: a.index)
    labels = [ast.rule_label(r, k) for k, r in enumerate(tree.rules)]
    for k, rule in enumerate(tree.rules):
        label = labels[k]
        written = {c.action.text: c for c in rule.consequents}
        appended: list[str] = []
        for action in declared:
            name = action.name.text
            value = learned.theta[(name, label)]
            if value == baseline.theta[(name, label)]:
                continue
            terms = action_terms(tree, action)
            consequent = written.get(name)
            if consequent is None:
                term, value_text = _learned_text(value, terms, default_name_of(tree, action))
                is_kw, and_kw = _keyword_case(text, rule.consequents[-1])
                tail = f" @ {value_text}" if value_text is not None else ""
                appended.append(f" {and_kw} {name} {is_kw} {term}{tail}")
                plan.added_consequents += 1
            else:
                term, value_text = _learned_text(value, terms, consequent.term.text)
                _patch_consequent(consequent, term, value_text, plan)
                plan.changed_consequents += 1
        if appended:
            at = rule.consequents[-1].span.end
            plan.patches.append(Patch(at, at, "".join(appended)))


def _patch_consequent(
    consequent: ast.Consequent, term: str, value_text: str | None, plan: ExportPlan
) -> None:
    term_span = consequent.term.span
    if term != consequent.term.text:
        plan.patches.append(Patch(term_span.start, term_span.end, term))
    if consequent.value is not None:
        if value_text is None:  # drop ` @ v`: the value is the term's own number
            plan.patches.append(Patch(term_span.end, consequent.value.span.end, ""))
        else:
            span = consequent.value.span
            plan.patches.append(Patch(span.start, span.end, value_text))
    elif value_text is not None:
        plan.patches.append(Patch(term_span.end, term_span.end, f" @ {value_text}"))


def param_slots(mf: ast.MembershipFn) -> dict[str, ast.Param]:
    names = ast.MEMBERSHIP_PARAMS[mf.kind]
    slots: dict[str, ast.Param] = {}
    position = 0
    for param in mf.params:
        if param.name is not None:
            slots[param.name.text] = param
        else:
            slots[names[position]] = param
            position += 1
    return slots


def _plan_memberships(tree, learned, baseline, membership_texts, plan: ExportPlan) -> None:
    for inp in tree.inputs:
        for set_def in inp.sets:
            key = (inp.name.text, set_def.name.text)
            new, old = learned.memberships[key], baseline.memberships[key]
            given = membership_texts.get(key, {})
            names = ast.MEMBERSHIP_PARAMS[set_def.mf.kind]
            moved = [name for name in names if new[name] != old[name] or name in given]
            if not moved:
                continue
            plan.changed_sets += 1
            if not set_def.learned:
                at = set_def.mf.kind_span.start
                plan.patches.append(Patch(at, at, "learned "))
            slots = param_slots(set_def.mf)
            for name in moved:
                span = slots[name].value.span
                value_text = given.get(name) or format_float32(new[name])
                plan.patches.append(Patch(span.start, span.end, value_text))
