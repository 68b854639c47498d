"""Semantic checks of a parsed tree: every problem in one run, as diagnostics.

Errors make a file unusable (unknown or duplicate names, invalid parameters, no rules);
warnings point at knowledge that is probably not what the author meant (unused sets,
conflicting rules, gaps in coverage, actions no rule favours). Each check is one
function, registered with the codes it emits (`checks.register`); the numeric checks
(coverage, dead regions) live in `coverage.py`. `check` runs them all.
"""

from __future__ import annotations

import math
import struct
from collections import defaultdict
from collections.abc import Iterable

from kfdqn.dsl import binding, coverage  # noqa: F401 - coverage registers its checks
from kfdqn.dsl.ast import (
    MEMBERSHIP_PARAMS,
    Abs,
    Action,
    And,
    Antecedent,
    Feature,
    Header,
    Is,
    KnowledgeFile,
    MembershipFn,
    Name,
    Not,
    Number,
    ObsSlice,
    Option,
    OutputBlock,
    Span,
    rule_label,
)
from kfdqn.dsl.builder import KFR105
from kfdqn.dsl.checks import Context, register, run_checks
from kfdqn.dsl.codes import declare
from kfdqn.dsl.diagnostics import Diagnostic, Note, did_you_mean
from kfdqn.dsl.grammar import RESERVED
from kfdqn.dsl.semantics import bind_params, condition_key, default_name_of, terms_of

FLOAT32_MAX = 3.4028234663852886e38
"""The largest float32. Rules are compiled to and run in float32 (as observations
are), so a number beyond it becomes ±inf there even though Python reads it fine."""

MIN_SIGMA = math.sqrt(0.5 / FLOAT32_MAX)
"""The narrowest gaussian float32 can compute: the compiled module uses −0.5/σ², which
overflows float32 below this σ (≈ 3.8e-20) and gives NaN at the set's centre."""

_SHOWN_DIGITS = 24


def shown(n: Number) -> str:
    """A number as the author wrote it, for a message; a very long one (a 5,000-digit
    literal) is cut to its start and its length, so the message stays one line."""
    text = n.text or repr(n.value)
    if len(text) <= _SHOWN_DIGITS:
        return text
    return f"{text[:_SHOWN_DIGITS]}… ({len(text):,} characters)"


def _float32(value: float) -> float:
    """`value` rounded to float32 (|value| ≤ FLOAT32_MAX)."""
    return struct.unpack("f", struct.pack("f", value))[0]


OPTIONS: dict[str, tuple[str, ...]] = {"or": ("max", "probsum")}
"""File options and their values (`option or = max`)."""


def membership_centre(mf: MembershipFn) -> float | None:
    """Where a set is "most itself": the gaussian's centre, the triangle's peak, the
    middle of the trapezoid's plateau, the sigmoid's midpoint."""
    named = bind_params(mf)
    if named is None:
        return None
    if mf.kind == "gaussian":
        return named["center"]
    if mf.kind == "triangle":
        return named["b"]
    if mf.kind == "trapezoid":
        return (named["b"] + named["c"]) / 2
    if mf.kind == "sigmoid":
        return named["center"]
    return None


KFR007 = declare("KFR007", "error", "unknown membership function")
KFR101 = declare("KFR101", "error", "unknown input")
KFR102 = declare("KFR102", "error", "unknown fuzzy set of an input")
KFR103 = declare("KFR103", "error", "unknown action")
KFR104 = declare("KFR104", "error", "unknown output term")
KFR106 = declare("KFR106", "error", "duplicate action index")
KFR107 = declare("KFR107", "error", "a keyword used as a name")
KFR108 = declare("KFR108", "error", "unknown option or option value")
KFR109 = declare("KFR109", "error", "more than one header or shared output block")
KFR110 = declare("KFR110", "error", "wrong arguments to a membership function")
KFR111 = declare(
    "KFR111", "error", "invalid membership parameter (sigma <= 0 or below float32, slope = 0)"
)
KFR112 = declare("KFR112", "error", "membership points out of order")
KFR113 = declare("KFR113", "error", "a number is NaN, infinite or beyond float32 (±3.4e38)")
KFR114 = declare("KFR114", "error", "empty universe (LO >= HI)")
KFR115 = declare("KFR115", "error", "empty observation slice")
KFR116 = declare("KFR116", "error", "negative rule weight")
KFR120 = declare("KFR120", "error", "the file has no rules")
KFR121 = declare("KFR121", "error", "no default term for an action a rule leaves out")
KFR122 = declare("KFR122", "error", "a rule names the same action twice")
KFR201 = declare("KFR201", "warning", "a set's centre lies outside its input's universe")
KFR202 = declare("KFR202", "warning", "unused fuzzy set")
KFR203 = declare("KFR203", "warning", "unused input")
KFR204 = declare("KFR204", "warning", "conflicting rules: same condition, different advice")
KFR205 = declare("KFR205", "warning", "duplicate rule: same condition, same advice")
KFR208 = declare("KFR208", "warning", "an action no rule favours")
KFR209 = declare("KFR209", "warning", "a rule with weight 0 never fires")


# ---------------------------------------------------------------------- helpers


def _number(ctx: Context, n: Number | None, what: str) -> bool:
    """KFR113 for NaN/inf and for numbers beyond float32 (they pass Python's float
    but become ±inf in the compiled rules: NaN in explain, play and training);
    True when the number is usable."""
    if n is None:
        return True
    if math.isnan(n.value) or math.isinf(n.value):
        ctx.add(
            KFR113,
            f"{what} is not a finite number ('{shown(n)}')",
            n.span,
            "numbers must be finite; 1e999 overflows to infinity",
        )
        return False
    if abs(n.value) > FLOAT32_MAX:
        ctx.add(
            KFR113,
            f"{what} is {shown(n)}, beyond float32's range (±{FLOAT32_MAX:.4g}), in "
            "which the rules are computed",
            n.span,
            "use numbers within ±3.4e38; rescale the scores (e.g. large = 20)",
        )
        return False
    return True


def _reserved(ctx: Context, name: Name, what: str) -> None:
    if name.text.lower() in RESERVED:
        ctx.add(
            KFR107,
            f"'{name.text}' is a keyword and cannot name {what}",
            name.span,
            "choose another name",
        )


def _unique(ctx: Context, names: Iterable[Name], what: str) -> dict[str, Name]:
    """First declaration of each name; KFR105 for the later ones."""
    first: dict[str, Name] = {}
    for name in names:
        if name.text in first:
            ctx.add(
                KFR105,
                f"{what} '{name.text}' is declared twice",
                name.span,
                "rename or remove one of them",
                [Note("first declared here", first[name.text].span)],
            )
        else:
            first[name.text] = name
    return first


def _expr(ctx: Context, expr) -> None:
    if isinstance(expr, Abs):
        _expr(ctx, expr.arg)
    elif isinstance(expr, Feature):
        _slice(ctx, expr.arg)


def _slice(ctx: Context, s: ObsSlice) -> None:
    a, b = s.start, s.stop
    if a is not None and b is not None and (a >= 0) == (b >= 0) and a >= b:
        ctx.add(
            KFR115,
            f"the slice obs[{a}:{b}] is empty",
            s.span,
            f"the start must come before the stop, e.g. obs[{b}:{a}]" if a > b else None,
        )


def _mf(ctx: Context, mf: MembershipFn, set_name: str) -> bool:
    names = MEMBERSHIP_PARAMS.get(mf.kind)
    if names is None:
        ctx.add(
            KFR007,
            f"unknown membership function '{mf.kind}'",
            mf.kind_span,
            did_you_mean(mf.kind, MEMBERSHIP_PARAMS),
        )
        return False
    ok = True
    for p in mf.params:
        ok = _number(ctx, p.value, f"a parameter of set '{set_name}'") and ok
    signature = f"{mf.kind}({', '.join(names)})"
    seen_keyword = False
    bound: dict[str, Number] = {}
    for i, p in enumerate(mf.params):
        if p.name is None:
            if seen_keyword:
                ctx.add(
                    KFR110,
                    "a positional argument after a keyword argument",
                    p.span,
                    f"write {signature}",
                )
                return False
            if i >= len(names):
                ctx.add(
                    KFR110,
                    f"{mf.kind} takes {len(names)} arguments, got {len(mf.params)}",
                    p.span,
                    f"write {signature}",
                )
                return False
            key = names[i]
        else:
            seen_keyword = True
            key = p.name.text
            if key not in names:
                ctx.add(
                    KFR110,
                    f"{mf.kind} has no parameter '{key}'",
                    p.name.span,
                    did_you_mean(key, names) or f"write {signature}",
                )
                return False
        if key in bound:
            ctx.add(
                KFR110, f"parameter '{key}' is given twice", p.span, f"write {signature}"
            )
            return False
        bound[key] = p.value
    missing = [n for n in names if n not in bound]
    if missing:
        ctx.add(
            KFR110,
            f"{mf.kind} is missing {', '.join(repr(m) for m in missing)}",
            mf.span,
            f"write {signature}",
        )
        return False
    if not ok:
        return False
    v = {k: n.value for k, n in bound.items()}
    if mf.kind == "gaussian" and v["sigma"] <= 0:
        ctx.add(
            KFR111,
            f"sigma must be positive, got {shown(bound['sigma'])}",
            bound["sigma"].span,
            "sigma is the width of the bell: try a positive number",
        )
        return False
    if mf.kind == "gaussian" and v["sigma"] < MIN_SIGMA:
        ctx.add(
            KFR111,
            f"sigma {shown(bound['sigma'])} is too small to compute in float32 (the "
            f"narrowest is {MIN_SIGMA:.2g})",
            bound["sigma"].span,
            "a set this sharp is a single point; use a width the input can resolve",
        )
        return False
    if mf.kind == "sigmoid" and _float32(v["slope"]) == 0:
        ctx.add(
            KFR111,
            "slope must not be 0 (the set would be 0.5 everywhere)"
            if v["slope"] == 0 else
            f"slope {shown(bound['slope'])} is 0 in float32 (the set would be 0.5 "
            "everywhere)",
            bound["slope"].span,
            "a positive slope rises, a negative one falls",
        )
        return False
    if mf.kind in ("triangle", "trapezoid"):
        keys = names
        for k1, k2 in zip(keys, keys[1:], strict=False):
            if v[k1] > v[k2]:
                ctx.add(
                    KFR112,
                    f"{mf.kind} points must be in order ({' <= '.join(keys)}), "
                    f"but {k1}={v[k1]:g} > {k2}={v[k2]:g}",
                    bound[k2].span,
                    "sort the points from left to right",
                )
                return False
            width = _float32(v[k2]) - _float32(v[k1])
            plateau = mf.kind == "trapezoid" and (k1, k2) == ("b", "c")
            if 0 < width < 1 / FLOAT32_MAX and not plateau:
                # 1 / width (the slope of that side) overflows float32.
                ctx.add(
                    KFR111,
                    f"{mf.kind} points {k1} and {k2} are too close to compute in "
                    f"float32 (a side {width:.2g} wide)",
                    bound[k2].span,
                    "make them equal (a vertical side) or further apart",
                )
                return False
    return True



# ---------------------------------------------------------------------- declarations


@register(KFR109, KFR107)
def check_header(ctx: Context) -> None:
    """One header at most; its name no keyword."""
    headers = [i for i in ctx.tree.items if isinstance(i, Header)]
    for extra in headers[1:]:
        ctx.add(
            KFR109,
            "a second `knowledge` header",
            extra.span,
            "keep one header",
            [Note("first header here", headers[0].span)],
        )
    for h in headers[:1]:
        _reserved(ctx, h.name, "the knowledge")


@register(KFR108, KFR105)
def check_options(ctx: Context) -> None:
    """Known options with known values, each set once."""
    seen: dict[str, Option] = {}
    for opt in ctx.tree.options:
        key = opt.name.text.lower()
        if key not in OPTIONS:
            ctx.add(
                KFR108,
                f"unknown option '{opt.name.text}'",
                opt.name.span,
                did_you_mean(opt.name.text, OPTIONS),
            )
            continue
        if key in seen:
            ctx.add(
                KFR105,
                f"option '{opt.name.text}' is set twice",
                opt.span,
                "keep one",
                [Note("first set here", seen[key].span)],
            )
            continue
        seen[key] = opt
        if opt.value.text.lower() not in OPTIONS[key]:
            ctx.add(
                KFR108,
                f"option '{opt.name.text}' cannot be '{opt.value.text}'",
                opt.value.span,
                did_you_mean(opt.value.text, OPTIONS[key])
                or f"one of: {', '.join(OPTIONS[key])}",
            )

# ------------------------------------------------------------------ inputs


@register(KFR105, KFR107, KFR113, KFR114, KFR115, KFR201, KFR007, KFR110, KFR111, KFR112)
def check_inputs(ctx: Context) -> None:
    """Inputs and their sets: unique names, finite non-empty universes, valid sets."""
    first = _unique(ctx, (i.name for i in ctx.tree.inputs), "input")
    by_name = {}
    for inp in ctx.tree.inputs:
        if by_name.get(inp.name.text) is None and first[inp.name.text] is inp.name:
            by_name[inp.name.text] = inp
        _reserved(ctx, inp.name, "an input")
        _expr(ctx, inp.expr)
        lo_ok = _number(ctx, inp.lo, "the universe's lower bound")
        hi_ok = _number(ctx, inp.hi, "the universe's upper bound")
        universe_ok = lo_ok and hi_ok
        if universe_ok and inp.lo.value >= inp.hi.value:
            ctx.add(
                KFR114,
                f"empty universe [{shown(inp.lo)}, {shown(inp.hi)}]"
                f" of input '{inp.name.text}': LO must be below HI",
                _join(inp.lo.span, inp.hi.span),
                "swap the bounds or widen them",
            )
            universe_ok = False
        _unique(ctx, (s.name for s in inp.sets), f"set of input '{inp.name.text}'")
        for s in inp.sets:
            _reserved(ctx, s.name, "a fuzzy set")
            ok = _mf(ctx, s.mf, s.name.text)
            if ok and universe_ok:
                centre = membership_centre(s.mf)
                if centre is not None and not inp.lo.value <= centre <= inp.hi.value:
                    ctx.add(
                        KFR201,
                        f"set '{s.name.text}' is centred at {centre:g}, outside the "
                        f"universe [{inp.lo.value:g}, {inp.hi.value:g}] of input "
                        f"'{inp.name.text}'",
                        s.mf.span,
                        "move the set inside the universe or widen the universe",
                    )
    ctx.inputs = by_name


@register(KFR105, KFR107, KFR106, binding.KFR303)
def check_actions(ctx: Context) -> None:
    """Actions: unique names and indices, none negative."""
    first = _unique(ctx, (a.name for a in ctx.tree.actions), "action")
    indexes: dict[int, Action] = {}
    for a in ctx.tree.actions:
        _reserved(ctx, a.name, "an action")
        if a.index < 0:
            ctx.add(
                binding.KFR303,
                f"action index {a.index} is negative",
                a.index_span,
                "action indices count from 0",
            )
        elif a.index in indexes:
            other = indexes[a.index]
            ctx.add(
                KFR106,
                f"actions '{other.name.text}' and '{a.name.text}' share index {a.index}",
                a.index_span,
                "give each action its own index",
                [Note(f"'{other.name.text}' declared here", other.span)],
            )
        else:
            indexes[a.index] = a
    ctx.actions = {n: next(a for a in ctx.tree.actions if a.name is first[n]) for n in first}


def _term_block(ctx: Context, block: OutputBlock, owner: str, visible: dict[str, float]) -> None:
    _unique(ctx, (t.name for t in block.terms), f"term of {owner}")
    for t in block.terms:
        _reserved(ctx, t.name, "an output term")
        _number(ctx, t.value, f"term '{t.name.text}'")
    if block.default is not None and block.default.text not in visible:
        ctx.add(
            KFR104,
            f"the default of {owner} names no declared term '{block.default.text}'",
            block.default.span,
            did_you_mean(block.default.text, visible),
        )


@register(KFR109, KFR105, KFR107, KFR113, KFR104)
def check_terms(ctx: Context) -> None:
    """One shared output block; each term block's terms and default."""
    tree = ctx.tree
    outputs = [i for i in tree.items if isinstance(i, OutputBlock)]
    for extra in outputs[1:]:
        ctx.add(
            KFR109,
            "a second shared `output` block",
            extra.span,
            "put every shared term into one `output { … }` block",
            [Note("first output block here", outputs[0].span)],
        )
    if outputs:
        _term_block(ctx, outputs[0], "the output block", terms_of(tree, None))
    for action in tree.actions:
        if action.terms is not None:
            owner = f"action '{action.name.text}'"
            _term_block(ctx, action.terms, owner, terms_of(tree, action))


# ---------------------------------------------------------------------- rules


@register(KFR120)
def check_has_rules(ctx: Context) -> None:
    """A file without rules gives no advice at all."""
    if ctx.tree.rules:
        return
    end = ctx.tree.span
    span = (
        Span(end.end_line, end.end_column, end.end_line, end.end_column, end.end, end.end)
        if end.line
        else end
    )
    ctx.add(
        KFR120, "the file has no rules", span, "add a rule: IF input IS set THEN action IS term"
    )


@register(KFR105, KFR107)
def check_rule_names(ctx: Context) -> None:
    """Rule names are unique and no keyword."""
    rules = ctx.tree.rules
    _unique(ctx, (r.name for r in rules if r.name is not None), "rule")
    for rule in rules:
        if rule.name is not None:
            _reserved(ctx, rule.name, "a rule")


@register(KFR101, KFR102)
def check_conditions(ctx: Context) -> None:
    """Every condition names a declared input and one of its sets (each unknown name
    once per rule)."""
    inputs = ctx.inputs
    sets_of = {name: {s.name.text for s in inp.sets} for name, inp in inputs.items()}
    for rule in ctx.tree.rules:
        reported: set[tuple[str, str]] = set()
        for atom in _atoms(rule.antecedent):
            inp = inputs.get(atom.input.text)
            if inp is None:
                if ("input", atom.input.text) in reported:
                    continue
                reported.add(("input", atom.input.text))
                ctx.add(
                    KFR101,
                    f"unknown input '{atom.input.text}'",
                    atom.input.span,
                    did_you_mean(atom.input.text, inputs),
                )
                continue
            set_names = sets_of[inp.name.text]
            if atom.set.text not in set_names and ("set", atom.set.text) not in reported:
                reported.add(("set", atom.set.text))
                ctx.add(
                    KFR102,
                    f"input '{inp.name.text}' has no set '{atom.set.text}'",
                    atom.set.span,
                    did_you_mean(atom.set.text, set_names),
                    [Note(f"input '{inp.name.text}' declared here", inp.name.span)],
                )


@register(KFR103, KFR122, KFR104, KFR113)
def check_consequents(ctx: Context) -> None:
    """Every consequent names a declared action (once per rule) and a term it sees."""
    actions = ctx.actions
    terms_by_action = {name: terms_of(ctx.tree, a) for name, a in actions.items()}
    for k, rule in enumerate(ctx.tree.rules):
        named: dict[str, Name] = {}
        for c in rule.consequents:
            if c.action.text not in actions:
                ctx.add(
                    KFR103,
                    f"unknown action '{c.action.text}'",
                    c.action.span,
                    did_you_mean(c.action.text, actions),
                )
                continue
            if c.action.text in named:
                ctx.add(
                    KFR122,
                    f"rule {rule_label(rule, k)} names action '{c.action.text}' twice",
                    c.action.span,
                    "keep one consequent",
                    [Note("first named here", named[c.action.text].span)],
                )
                continue
            named[c.action.text] = c.action
            visible = terms_by_action[c.action.text]
            if c.term.text not in visible:
                ctx.add(
                    KFR104,
                    f"action '{c.action.text}' has no output term '{c.term.text}'",
                    c.term.span,
                    did_you_mean(c.term.text, visible),
                )
            if c.value is not None:
                _number(ctx, c.value, "a learned consequent")


@register(KFR121)
def check_defaults(ctx: Context) -> None:
    """An action a rule leaves out needs a default term (said once per action)."""
    actions = ctx.actions
    default_by_action = {name: default_name_of(ctx.tree, a) for name, a in actions.items()}
    reported: set[str] = set()
    for k, rule in enumerate(ctx.tree.rules):
        named = {c.action.text for c in rule.consequents}
        for name, action in actions.items():
            if name in named or name in reported or default_by_action[name] is not None:
                continue
            reported.add(name)
            ctx.add(
                KFR121,
                f"rule {rule_label(rule, k)} does not name action "
                f"'{name}', and no default term gives it a score",
                rule.span,
                "add `default TERM` to the output block",
                [Note(f"action '{name}' declared here", action.span)],
            )


@register(KFR113, KFR116, KFR209)
def check_weights(ctx: Context) -> None:
    """Rule weights are finite and not negative; a weight of 0 is a warning."""
    for k, rule in enumerate(ctx.tree.rules):
        if rule.weight is None or not _number(ctx, rule.weight, "a rule weight"):
            continue
        if rule.weight.value < 0:
            ctx.add(
                KFR116,
                f"rule weight {rule.weight.text or rule.weight.value} is negative",
                rule.weight.span,
                "a weight scales the firing strength: use a number >= 0",
            )
        elif rule.weight.value == 0:
            ctx.add(
                KFR209,
                f"rule {rule_label(rule, k)} has weight 0 and never fires",
                rule.weight.span,
                "remove the rule or give it a weight > 0",
            )


@register(KFR202, KFR203)
def check_unused(ctx: Context) -> None:
    """Inputs and sets no rule uses (only said of a file that has rules)."""
    rules = ctx.tree.rules
    if not rules:
        return
    used_sets: dict[str, set[str]] = defaultdict(set)
    for rule in rules:
        for atom in _atoms(rule.antecedent):
            if atom.input.text in ctx.inputs:
                used_sets[atom.input.text].add(atom.set.text)
    for name, inp in ctx.inputs.items():
        if name not in used_sets:
            ctx.add(
                KFR203,
                f"input '{name}' is used by no rule",
                inp.name.span,
                "use it in a rule or remove it",
            )
            continue
        for s in inp.sets:
            if s.name.text not in used_sets[name]:
                ctx.add(
                    KFR202,
                    f"set '{s.name.text}' of input '{name}' is used by no rule",
                    s.name.span,
                    "use it in a rule or remove it",
                )


# ---------------------------------------------------------------------- advice


@register(KFR204, KFR205, KFR208, stage="advice")
def check_advice(ctx: Context) -> None:
    """Conflicts and duplicates among rules, and actions no rule favours."""
    tree = ctx.tree
    rules, actions = tree.rules, ctx.actions
    order = sorted(actions.values(), key=lambda a: a.index)
    terms = {a.name.text: terms_of(tree, a) for a in order}
    defaults = {
        a.name.text: terms[a.name.text].get(default_name_of(tree, a) or "", 0.0) for a in order
    }
    favoured: set[str] = set()
    seen: dict[object, tuple[int, tuple[float, ...]]] = {}
    # The advice of each distinct list of consequents, worked out once (most rules of a
    # large file share theirs with many others).
    columns: dict[object, tuple[float, ...]] = {}
    ctx.keys = keys = [condition_key(rule.antecedent) for rule in rules]
    for k, (rule, key) in enumerate(zip(rules, keys, strict=True)):
        consequents = rule.consequents
        if len(consequents) == 1 and consequents[0].value is None:
            said: object = (consequents[0].action.text, consequents[0].term.text)
        else:
            said = tuple((c.action.text, c.term.text, None if c.value is None else c.value.value)
                         for c in consequents)  # fmt: skip
        column = columns.get(said)
        if column is None:
            given = {
                c.action.text: (
                    c.value.value if c.value is not None else terms[c.action.text][c.term.text]
                )
                for c in consequents
            }
            column = tuple(given.get(a.name.text, defaults[a.name.text]) for a in order)
            columns[said] = column
            if column and max(column) > min(column):
                top = max(column)
                best = (a.name.text for a, v in zip(order, column, strict=True) if v == top)
                favoured.update(best)
        if key in seen:
            j, other = seen[key]
            first = rules[j]
            if other != column:
                ctx.add(
                    KFR204,
                    f"rule {rule_label(rule, k)} has the same condition as rule "
                    f"{rule_label(first, j)} but different advice",
                    rule.span,
                    "merge the two rules or make their conditions differ",
                    [Note(f"rule {rule_label(first, j)} here", first.span)],
                )
            else:
                ctx.add(
                    KFR205,
                    f"rule {rule_label(rule, k)} repeats rule {rule_label(first, j)}",
                    rule.span,
                    "remove one of them",
                    [Note(f"rule {rule_label(first, j)} here", first.span)],
                )
        else:
            seen[key] = (k, column)
    for a in order:
        if a.name.text not in favoured:
            ctx.add(
                KFR208,
                f"no rule favours action '{a.name.text}'",
                a.name.span,
                f"add a rule whose advice ranks '{a.name.text}' highest, or remove the action",
            )


def _join(a: Span, b: Span) -> Span:
    return Span(a.line, a.column, b.end_line, b.end_column, a.start, b.end)


def _atoms(a: Antecedent) -> list[Is]:
    if type(a) is Is:
        return [a]
    if type(a) is And and all(type(o) is Is for o in a.operands):  # the common case
        return list(a.operands)  # type: ignore[arg-type]
    out: list[Is] = []
    stack = [a]
    while stack:
        node = stack.pop()
        if isinstance(node, Is):
            out.append(node)
        elif isinstance(node, Not):
            stack.append(node.operand)
        else:
            stack.extend(reversed(node.operands))
    return out


def check(tree: KnowledgeFile, filename: str = "<string>") -> list[Diagnostic]:
    """All semantic diagnostics of a parsed tree: every registered check (the advice
    and numeric coverage checks only when the tree has no errors)."""
    return run_checks(tree, filename)
