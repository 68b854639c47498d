"""The fuzzy system every format reads into and writes from, and its mapping to `.kfr`.

`System` is what FuzzyLite (`.fll`), MATLAB (`.fis`) and FCL (`.fcl`) can all say
about a zero-order Takagi–Sugeno controller that kfdqn can run unchanged:

* inputs over a finite range, each set one of the four kinds both sides have;
* one output per action, each with constant terms;
* rules whose consequent gives a term to *every* output (kfdqn normalises a rule's
  firing over all rules, for all actions at once: `zeta_k = f_k / sum_j f_j`, so a
  FuzzyLite rule that leaves an output out would change that output's denominator,
  which `.kfr` cannot say);
* product AND, probabilistic-sum or max OR, weighted average, rule weights.

Readers check their format's constructs against this and refuse the rest with the
place and the construct named; `system_from_tree` and `tree_from_system` map it to and
from the `.kfr` syntax tree. What `.kfr` says and the formats have no place for (the
`obs[i]` an input reads, the env, which term is an action's default, rule names, the
comments) travels as metadata the writers put where their format allows it; a reader
uses it only when it agrees with the model's content (see `fll.py`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Literal

from kfdqn.dsl import ast
from kfdqn.dsl.analysis import RESERVED
from kfdqn.dsl.printer import format_number
from kfdqn.errors import KfdqnError

Kind = Literal["gaussian", "triangle", "trapezoid", "sigmoid"]
OrMode = Literal["probsum", "max"]


class ConversionError(KfdqnError):
    """A model that cannot be converted exactly; the message names the file, line and
    column, and the construct. Exit code 1."""


@dataclass(frozen=True)
class Where:
    """A place in a source file (1-based line and column; 0 when unknown)."""

    file: str
    line: int = 0
    column: int = 0

    def __str__(self) -> str:
        if self.line <= 0:
            return self.file
        return f"{self.file}:{self.line}:{self.column or 1}"

    @classmethod
    def of(cls, file: str, span: ast.Span) -> Where:
        return cls(file, span.line, span.column)

    def span(self) -> ast.Span:
        """A span pointing here (no offsets: nodes built by a reader have no kfr text)."""
        return ast.Span(self.line, self.column, self.line, self.column, 0, 0)


def refuse(where: Where, message: str, hint: str | None = None) -> ConversionError:
    return ConversionError(f"{where}: {message}", hint)


def number(value: float, text: str | None = None) -> ast.Number:
    """A kfr number; `text` is kept when it is the spelling of `value` the printer keeps
    (so `0.50` stays `0.50` through a conversion)."""
    candidate = ast.Number(float(value), text or "")
    return ast.Number(float(value), format_number(candidate))


def spell(n: ast.Number) -> str:
    """A number as every format reads it: the author's spelling when it is plain."""
    return format_number(n)


# ---------------------------------------------------------------------------
# The system


@dataclass
class FuzzySet:
    name: str
    kind: Kind
    params: tuple[ast.Number, ...]
    """In `ast.MEMBERSHIP_PARAMS[kind]` order, as kfdqn means them."""
    where: Where
    learned: bool = False
    comments: tuple[str, ...] = ()
    trailing: str | None = None


@dataclass
class InputVar:
    name: str
    lo: ast.Number
    hi: ast.Number
    sets: list[FuzzySet]
    where: Where
    binding: ast.InputExpr | None = None
    """What the input reads (`obs[i]`, ...), when the source says."""
    comments: tuple[str, ...] = ()
    trailing: str | None = None
    end_comments: tuple[str, ...] = ()


@dataclass
class OutputTerm:
    name: str
    value: ast.Number
    where: Where


@dataclass
class OutputVar:
    name: str
    terms: list[OutputTerm]
    where: Where
    index: int | None = None
    """The action index, when the source says (else its position)."""

    def term(self, name: str) -> OutputTerm | None:
        return next((t for t in self.terms if t.name == name), None)


@dataclass
class Conclusion:
    output: str
    term: str
    where: Where


@dataclass
class SystemRule:
    antecedent: ast.Antecedent
    conclusions: list[Conclusion]
    where: Where
    name: str | None = None
    weight: ast.Number | None = None
    comments: tuple[str, ...] = ()
    trailing: str | None = None
    explicit: int | None = None
    """How many leading conclusions the `.kfr` rule names itself (the rest are its
    actions' defaults); None: every conclusion that is not the default."""


@dataclass
class System:
    name: str
    inputs: list[InputVar]
    outputs: list[OutputVar]
    rules: list[SystemRule]
    where: Where
    disjunction: OrMode = "probsum"
    env: str | None = None
    has_header: bool = True
    header_comments: tuple[str, ...] = ()
    header_trailing: str | None = None
    options: list[ast.Option] = field(default_factory=list)
    declarations: list[ast.Action | ast.OutputBlock] = field(default_factory=list)
    """The `.kfr` action and output declarations, when the source carries them: they
    say which term is each action's default. Used only if they agree with `outputs`."""
    declarations_where: Where | None = None
    trailing_comments: tuple[str, ...] = ()
    notes: list[str] = field(default_factory=list)
    """What a reader wants the user to know (e.g. a vertical edge at the range's end)."""

    def output(self, name: str) -> OutputVar | None:
        return next((o for o in self.outputs if o.name == name), None)


LEARNED_SUFFIX = "_r"
"""A learned consequent `a IS large @ 0.91` of rule k becomes the term `large_r{k}`."""


def learned_term_name(term: str, rule_index: int) -> str:
    return f"{term}{LEARNED_SUFFIX}{rule_index}"


# ---------------------------------------------------------------------------
# .kfr tree -> System (for writing)


def _effective_terms(tree: ast.KnowledgeFile) -> dict[str, tuple[list[ast.OutputTerm], str | None]]:
    """Per action: its terms (shared ones, then its own; an own term overrides a shared
    one of the same name, as `kfdqn.fuzzy.spec` reads them) and its default term."""
    shared = tree.output
    shared_terms = list(shared.terms) if shared else []
    shared_default = shared.default.text if shared and shared.default else None
    out: dict[str, tuple[list[ast.OutputTerm], str | None]] = {}
    for action in tree.actions:
        terms = {t.name.text: t for t in shared_terms}
        default = shared_default
        if action.terms is not None:
            for t in action.terms.terms:
                terms[t.name.text] = t
            if action.terms.default is not None:
                default = action.terms.default.text
        out[action.name.text] = (list(terms.values()), default)
    return out


def system_from_tree(tree: ast.KnowledgeFile, filename: str) -> System:
    """The system a checked `.kfr` tree means, with its layout as metadata."""
    header = tree.header
    inputs: list[InputVar] = []
    for inp in tree.inputs:
        sets = []
        for s in inp.sets:
            params = _positional(s.mf)
            sets.append(FuzzySet(s.name.text, s.mf.kind, params, Where.of(filename, s.span),
                                 s.learned, s.comments, s.trailing_comment))
        inputs.append(InputVar(inp.name.text, inp.lo, inp.hi, sets, Where.of(filename, inp.span),
                               inp.expr, inp.comments, inp.trailing_comment, inp.end_comments))

    effective = _effective_terms(tree)
    actions = sorted(tree.actions, key=lambda a: a.index)
    outputs: list[OutputVar] = []
    for action in actions:
        terms, _ = effective[action.name.text]
        outputs.append(OutputVar(
            action.name.text,
            [OutputTerm(t.name.text, t.value, Where.of(filename, t.span)) for t in terms],
            Where.of(filename, action.span), action.index,
        ))
    by_name = {o.name: o for o in outputs}

    rules: list[SystemRule] = []
    for k, rule in enumerate(tree.rules):
        conclusions: list[Conclusion] = []
        named = set()
        for c in rule.consequents:
            where = Where.of(filename, c.span)
            named.add(c.action.text)
            term = c.term.text
            if c.value is not None:
                # A learned score: a term of its own, so the number is exact.
                out = by_name[c.action.text]
                term = learned_term_name(c.term.text, k)
                if out.term(term) is not None:
                    raise refuse(where, f"the learned value of rule {ast.rule_label(rule, k)} "
                                 f"needs the term name '{term}', which action "
                                 f"'{out.name}' already declares",
                                 "rename that term")
                out.terms.append(OutputTerm(term, c.value, where))
            conclusions.append(Conclusion(c.action.text, term, where))
        for action in actions:
            if action.name.text not in named:
                default = effective[action.name.text][1]
                if default is None:  # the checks (KFR121) make this unreachable
                    raise refuse(Where.of(filename, rule.span),
                                 f"rule {ast.rule_label(rule, k)} leaves out action "
                                 f"'{action.name.text}', which has no default term")
                conclusions.append(Conclusion(action.name.text, default,
                                              Where.of(filename, rule.span)))
        rules.append(SystemRule(rule.antecedent, conclusions, Where.of(filename, rule.span),
                                rule.name.text if rule.name else None, rule.weight,
                                rule.comments, rule.trailing_comment,
                                explicit=len(rule.consequents)))

    or_mode: OrMode = "probsum"
    for option in tree.options:
        if option.name.text.lower() == "or":
            or_mode = "max" if option.value.text.lower() == "max" else "probsum"
    declarations = [i for i in tree.items if isinstance(i, (ast.Action, ast.OutputBlock))]
    return System(
        name=header.name.text if header else "knowledge",
        inputs=inputs, outputs=outputs, rules=rules,
        where=Where(filename, 1, 1),
        disjunction=or_mode,
        env=header.env.text if header and header.env else None,
        has_header=header is not None,
        header_comments=header.comments if header else (),
        header_trailing=header.trailing_comment if header else None,
        options=list(tree.options),
        declarations=declarations,
        trailing_comments=tree.trailing_comments,
    )


def _positional(mf: ast.MembershipFn) -> tuple[ast.Number, ...]:
    names = ast.MEMBERSHIP_PARAMS[mf.kind]
    values: dict[str, ast.Number] = {}
    position = 0
    for p in mf.params:
        if p.name is not None:
            values[p.name.text] = p.value
        else:
            values[names[position]] = p.value
            position += 1
    return tuple(values[n] for n in names)


# ---------------------------------------------------------------------------
# System -> .kfr tree (for reading)


def _name(text: str, where: Where | None = None) -> ast.Name:
    return ast.Name(text, where.span() if where else ast.NO_SPAN)


def _default_layout(system: System) -> list[ast.Action | ast.OutputBlock]:
    """Actions and terms when the source says nothing of kfdqn's layout: one shared
    output block when every output has the same terms, else a block per action; no
    default term, so every rule names every action."""
    def block(out: OutputVar) -> ast.OutputBlock:
        return ast.OutputBlock(tuple(ast.OutputTerm(_name(t.name), t.value)
                                     for t in out.terms))

    first = system.outputs[0]
    same = all([(t.name, t.value.value) for t in o.terms]
               == [(t.name, t.value.value) for t in first.terms] for o in system.outputs)
    items: list[ast.Action | ast.OutputBlock] = []
    for i, out in enumerate(system.outputs):
        index = out.index if out.index is not None else i
        items.append(ast.Action(_name(out.name), index, None if same else block(out)))
    if same:
        items.append(block(first))
    return items


def _layout_agrees(system: System, decls: list[ast.Action | ast.OutputBlock]) -> str | None:
    """None when the carried declarations mean exactly the outputs' terms (apart from
    learned terms); else why not."""
    tree = ast.KnowledgeFile(tuple(decls))
    actions = {a.name.text: a for a in tree.actions}
    if set(actions) != {o.name for o in system.outputs} or len(tree.actions) != len(actions):
        return "its actions are not the model's outputs"
    effective = _effective_terms(tree)
    for i, out in enumerate(system.outputs):
        index = out.index if out.index is not None else i
        if actions[out.name].index != index:
            return f"action '{out.name}' has another index"
        declared = {t.name.text: t.value.value for t in effective[out.name][0]}
        mine = {t.name: t.value.value for t in out.terms}
        for name, value in mine.items():
            if name in declared:
                if declared[name] != value:
                    return f"term '{name}' of '{out.name}' has another value"
            elif not _is_learned_name(name, declared):
                return f"'{out.name}' has the term '{name}', which it does not declare"
        if any(name not in mine for name in declared):
            return f"'{out.name}' lacks a declared term"
    return None


def _is_learned_name(name: str, declared: dict[str, float]) -> bool:
    base, sep, k = name.rpartition(LEARNED_SUFFIX)
    return bool(sep) and k.isdigit() and base in declared


def tree_from_system(system: System, bindings: dict[str, ast.InputExpr] | None = None,
                     env: str | None = None) -> ast.KnowledgeFile:
    """The `.kfr` tree of a system. Every input needs a binding (from `bindings`, else
    the source's own); raises ConversionError naming those without one."""
    bindings = bindings or {}
    unknown = sorted(set(bindings) - {i.name for i in system.inputs})
    if unknown:
        raise ConversionError(
            f"--bind names no input of {system.where.file}: {', '.join(unknown)}",
            "inputs: " + ", ".join(i.name for i in system.inputs))
    missing = [i.name for i in system.inputs if i.name not in bindings and i.binding is None]
    if missing:
        raise ConversionError(
            f"{system.where.file} does not say which observation value each input reads: "
            f"{', '.join(missing)}",
            "bind them, e.g. " + " ".join(f"--bind {n}=obs[{k}]" for k, n in enumerate(missing))
            + " (or --bind-file FILE with one NAME = obs[i] a line)")

    items: list[ast.Item] = []
    env = env or system.env
    if system.has_header or env:
        items.append(ast.Header(_name(system.name), _name(env) if env else None,
                                system.header_comments, system.header_trailing))

    # An option line the source carried stays as written if it still says what the
    # rule block does; a disjunction it does not say becomes an option line.
    options = []
    said = "probsum"
    for option in system.options:
        if option.name.text.lower() == "or":
            said = option.value.text.lower()
            if said != system.disjunction:
                continue
        options.append(option)
    if system.disjunction == "max" and said != "max":
        options.append(ast.Option(_name("or"), _name("max")))
    items += options

    for inp in system.inputs:
        sets = []
        for s in inp.sets:
            mf = ast.MembershipFn(s.kind, tuple(ast.Param(p) for p in s.params))
            sets.append(ast.SetDef(_name(s.name), mf, s.learned, s.comments, s.trailing))
        expr = bindings.get(inp.name) or inp.binding
        assert expr is not None
        items.append(ast.Input(_name(inp.name), expr, inp.lo, inp.hi, tuple(sets),
                               inp.comments, inp.trailing, end_comments=inp.end_comments))

    decls = system.declarations
    layout_ok = bool(decls)
    if decls:
        why = _layout_agrees(system, decls)
        if why is not None:
            system.notes.append(
                f"{system.declarations_where or system.where.file}: the kfdqn declarations "
                f"carried in the file no longer match the model ({why}); "
                "actions and terms are taken from the model itself")
            layout_ok = False
    if not layout_ok:
        decls = _default_layout(system)
    items += decls

    defaults = {a: d for a, (_, d) in _effective_terms(ast.KnowledgeFile(tuple(decls))).items()}
    if not layout_ok:
        defaults = {a: None for a in defaults}
    declared_terms = {a: {t.name.text for t in ts} for a, (ts, _) in
                      _effective_terms(ast.KnowledgeFile(tuple(decls))).items()}
    for rule in system.rules:
        consequents = []
        for j, c in enumerate(rule.conclusions):
            out = system.output(c.output)
            assert out is not None
            term = out.term(c.term)
            assert term is not None
            if layout_ok and c.term not in declared_terms[c.output]:
                base = c.term.rpartition(LEARNED_SUFFIX)[0]
                consequents.append(ast.Consequent(_name(c.output, c.where),
                                                  _name(base, c.where), term.value))
                continue
            # A conclusion is left out when it is the action's default, unless the
            # source says the .kfr rule named it itself.
            keep = not layout_ok or c.term != defaults.get(c.output)
            if rule.explicit is not None and j < rule.explicit:
                keep = True
            if keep:
                consequents.append(ast.Consequent(_name(c.output, c.where),
                                                  _name(c.term, c.where)))
        items.append(ast.Rule(rule.antecedent, tuple(consequents),
                              _name(rule.name) if rule.name else None, rule.weight,
                              rule.comments, rule.trailing))
    return ast.KnowledgeFile(tuple(items), system.trailing_comments)


# ---------------------------------------------------------------------------
# Checks shared by the readers


def check_edges(where: Where, kind: Kind, params: list[float], lo: float, hi: float,
                set_name: str, notes: list[str]) -> None:
    """kfdqn reads a zero-width side of a triangle or trapezoid (`a = b`) as a shoulder
    (1 all the way out); FuzzyLite, MATLAB and FCL read `a = b` as a vertical edge (0
    beyond it). The two agree on the input's range when the edge is at or beyond the
    range's end; anywhere inside it they differ, so that is refused."""
    if kind not in ("triangle", "trapezoid"):
        return
    left, right = params[0], params[-1]
    first_top = params[1]
    last_top = params[-2]
    if left == first_top and left > lo:
        raise refuse(where, f"set '{set_name}' rises straight up at {left:g}, inside the "
                     f"range [{lo:g}, {hi:g}]: kfdqn reads a zero-width side as a shoulder",
                     "write -inf for a shoulder (1 to the left), or start the side "
                     "at or before the range's lower end")
    if right == last_top and right < hi:
        raise refuse(where, f"set '{set_name}' drops straight down at {right:g}, inside "
                     f"the range [{lo:g}, {hi:g}]: kfdqn reads a zero-width side as a "
                     "shoulder",
                     "write inf for a shoulder (1 to the right), or end the side at or "
                     "after the range's upper end")
    for edge, at in ((left == first_top, left), (right == last_top, right)):
        if edge and math.isfinite(at) and lo < hi:
            notes.append(f"{where}: set '{set_name}' has a vertical edge at {at:g}, at the "
                         f"end of the range [{lo:g}, {hi:g}]: kfdqn reads it as a "
                         "shoulder; the two agree on the range")


def check_kind(where: Where, kind: Kind, values: list[float], set_name: str) -> None:
    """The parameter checks `kfdqn lint` makes (KFR111/KFR112), as conversion errors."""
    if any(not math.isfinite(v) for v in values):
        raise refuse(where, f"set '{set_name}' has a parameter that is not a finite number")
    if kind == "gaussian" and not values[1] > 0:
        raise refuse(where, f"gaussian '{set_name}' has standard deviation {values[1]:g}; "
                     "kfdqn needs it > 0")
    if kind == "sigmoid" and values[1] == 0:
        raise refuse(where, f"sigmoid '{set_name}' has slope 0")
    if kind in ("triangle", "trapezoid") and any(
            b < a for a, b in zip(values, values[1:], strict=False)):
        raise refuse(where, f"{kind} '{set_name}' has its points out of order")


def shoulder_params(where: Where, kind: Kind, raw: list[tuple[float, str]],
                    set_name: str) -> tuple[ast.Number, ...]:
    """kfdqn parameters of a triangle/trapezoid whose ends may be -inf/inf (FuzzyLite's
    shoulders): an infinite end takes the value of the top next to it, which kfdqn reads
    as the same shoulder."""
    values = [v for v, _ in raw]
    texts = [t for _, t in raw]
    if kind == "triangle":
        if math.isinf(values[1]):
            raise refuse(where, f"triangle '{set_name}' has an infinite top")
        if values[0] == -math.inf:
            values[0], texts[0] = values[1], texts[1]
        if values[2] == math.inf:
            values[2], texts[2] = values[1], texts[1]
    else:
        # -inf -inf c d: 1 up to c; a b inf inf: 1 from b on.
        if values[0] == -math.inf:
            if values[1] == -math.inf:
                values[1], texts[1] = values[2], texts[2]
            values[0], texts[0] = values[1], texts[1]
        if values[3] == math.inf:
            if values[2] == math.inf:
                values[2], texts[2] = values[1], texts[1]
            values[3], texts[3] = values[2], texts[2]
    return tuple(number(v, t) for v, t in zip(values, texts, strict=True))


_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def kfr_name(raw: str, where: Where, notes: list[str], what: str) -> str:
    """`raw` as a `.kfr` name: kept when it is one; else its other characters become
    `_` (MATLAB allows 'Food-Quality'), said in a note. A reserved word gets a `_`."""
    name = raw
    if not _NAME.match(name):
        name = "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in raw) or "_"
        if not (name[0].isalpha() or name[0] == "_") or not name.isascii():
            name = "_" + "".join(ch if ch.isascii() else "_" for ch in name)
    if name.lower() in RESERVED:
        name += "_"
    if name != raw:
        notes.append(f"{where}: {what} '{raw}' is named '{name}' in .kfr")
    return name


def uses(antecedent: ast.Antecedent, kind: type) -> bool:
    """Whether the condition has a node of `kind` (ast.And, ast.Or)."""
    if isinstance(antecedent, kind):
        return True
    if isinstance(antecedent, ast.Not):
        return uses(antecedent.operand, kind)
    if isinstance(antecedent, (ast.And, ast.Or)):
        return any(uses(o, kind) for o in antecedent.operands)
    return False


def check_rules(system: System, not_summed: dict[str, tuple[Where, str]]) -> None:
    """What every format's rules must say to mean what kfdqn computes: each rule gives
    every output exactly one term, weights are not negative, and an output whose
    activations are aggregated by something other than a sum gets each term from one
    rule at most (then no two activations ever meet, and the aggregation is moot)."""
    if not system.rules:
        raise refuse(system.where, "the model has no rules")
    if not system.outputs:
        raise refuse(system.where, "the model has no output variable")
    names = [o.name for o in system.outputs]
    givers: dict[tuple[str, str], int] = {}
    for k, rule in enumerate(system.rules):
        given = [c.output for c in rule.conclusions]
        for out in names:
            count = given.count(out)
            if count == 0:
                raise refuse(rule.where, f"rule {k + 1} gives no term to output '{out}': "
                             "kfdqn normalises every rule's firing over all rules for all "
                             "actions, so each rule must score every output",
                             f"add 'and {out} is TERM' to the rule")
            if count > 1:
                raise refuse(rule.where, f"rule {k + 1} gives output '{out}' two terms")
        if rule.weight is not None and rule.weight.value < 0:
            raise refuse(rule.where, f"rule {k + 1} has the negative weight "
                         f"{rule.weight.value:g}")
        for c in rule.conclusions:
            if c.output in not_summed:
                key = (c.output, c.term)
                if key in givers:
                    where, how = not_summed[c.output]
                    raise refuse(where, f"output '{c.output}' aggregates with {how}, and rules "
                                 f"{givers[key] + 1} and {k + 1} both give it '{c.term}': "
                                 "kfdqn adds the two",
                                 "use aggregation: none (a sum) for a Takagi-Sugeno output")
                givers[key] = k
