"""What a checked tree means, in plain Python: the output terms each action sees, and the
initial consequent matrix θ[a, k]. Shared by the checks (conflicts, favoured actions)
and available to anyone who needs the numbers without torch.

Also: a membership function's parameters by name (`bind_params`), and when two
conditions mean the same (`condition_key`).

Term resolution: an action that declares its own terms sees the shared `output` terms
overridden by its own (same name → its own number); its default is its own `default`
when it gives one, else the shared one. θ[a, k] is the `@ value` of rule k's consequent
for action a when written, else the number of its term, else the action's default.
"""

from __future__ import annotations

from kfdqn.dsl.ast import (
    MEMBERSHIP_PARAMS,
    Action,
    And,
    Antecedent,
    Is,
    KnowledgeFile,
    MembershipFn,
    Not,
)


def terms_of(tree: KnowledgeFile, action: Action | None) -> dict[str, float]:
    shared = tree.output
    terms = {t.name.text: t.value.value for t in shared.terms} if shared else {}
    if action is not None and action.terms is not None:
        terms.update({t.name.text: t.value.value for t in action.terms.terms})
    return terms


def default_name_of(tree: KnowledgeFile, action: Action | None) -> str | None:
    if action is not None and action.terms is not None and action.terms.default is not None:
        return action.terms.default.text
    shared = tree.output
    return shared.default.text if shared is not None and shared.default is not None else None


def default_of(tree: KnowledgeFile, action: Action | None) -> float | None:
    name = default_name_of(tree, action)
    return None if name is None else terms_of(tree, action).get(name)


def initial_theta(tree: KnowledgeFile, n_actions: int | None = None) -> list[list[float]]:
    """θ as rows per action index (0 .. n_actions-1) and columns per rule in file order.
    An index no action declares gets the shared default (0.0 when there is none)."""
    actions = {a.index: a for a in tree.actions}
    if n_actions is None:
        n_actions = max(actions, default=-1) + 1
    by_name = {a.name.text: a for a in tree.actions}
    rows: list[list[float]] = []
    rules = tree.rules
    shared_default = default_of(tree, None)
    for index in range(n_actions):
        action = actions.get(index)
        terms = terms_of(tree, action)
        default = default_of(tree, action) if action is not None else shared_default
        row = []
        for rule in rules:
            value = default
            for c in rule.consequents:
                if action is not None and by_name.get(c.action.text) is action:
                    value = c.value.value if c.value is not None else terms.get(c.term.text)
            row.append(0.0 if value is None else float(value))
        rows.append(row)
    return rows


def bind_params(mf: MembershipFn) -> dict[str, float] | None:
    """Parameters by name (positional, then keyword), or None when they do not fit."""
    names = MEMBERSHIP_PARAMS.get(mf.kind)
    if names is None:
        return None
    bound: dict[str, float] = {}
    for i, p in enumerate(mf.params):
        key = p.name.text if p.name is not None else (names[i] if i < len(names) else None)
        if key is None or key not in names or key in bound:
            return None
        bound[key] = p.value.value
    return bound if len(bound) == len(names) else None


def condition_key(a: Antecedent) -> object:
    """Equal for conditions that mean the same up to the order of AND / OR operands."""
    if type(a) is And:  # the common case, a conjunction of `x IS s`, inlined
        atoms = []
        for o in a.operands:
            if type(o) is not Is:
                break
            atoms.append(("is", o.input.text, o.set.text, o.hedges, o.negated))
        else:
            return ("and", frozenset(atoms))
    if isinstance(a, Is):
        return ("is", a.input.text, a.set.text, a.hedges, a.negated)
    if isinstance(a, Not):
        return ("not", condition_key(a.operand))
    kind = "and" if isinstance(a, And) else "or"
    return (kind, frozenset(condition_key(o) for o in a.operands))
