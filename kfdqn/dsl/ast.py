"""Typed syntax tree of a `.kfr` knowledge file.

Every node is a frozen dataclass with slots (no per-node `__dict__`: a 10,000-rule
file is some 200,000 nodes, and smaller ones are quicker to make, to read and for the
garbage collector to walk). Source positions (`span`) and the literal text of
numbers are carried for diagnostics and for the exporter, but they take no part in
equality: two trees that say the same thing compare equal however they were laid out,
which is what `loads(dumps(tree)) == tree` relies on.

This module is the contract between the parser, the checks, the compiler and the
exporter. It imports nothing heavy (no torch, no gymnasium, no lark).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, NamedTuple

# ---------------------------------------------------------------------------
# Positions


class Span(NamedTuple):
    """A region of the source text.

    `line`/`column` are 1-based and point at the first character; `end_line`/`end_column`
    point one past the last character (so a one-character token at column 5 ends at 6).
    `start`/`end` are 0-based character offsets into the decoded text (after a BOM is
    removed), used by the exporter to patch the original text in place.

    A named tuple rather than a dataclass: a parse makes about twenty spans per rule,
    and a tuple is made in a fraction of a frozen dataclass's time (equality, hashing,
    `repr` and field access are the same; a span is also a 6-tuple of ints).
    """

    line: int
    column: int
    end_line: int
    end_column: int
    start: int
    end: int


NO_SPAN = Span(0, 0, 0, 0, 0, 0)
"""The span of a node made in code rather than parsed."""


def _span_field() -> Span:
    return field(default=NO_SPAN, compare=False, repr=False)


# The parser makes some forty nodes per rule. A frozen dataclass's `__init__` handles
# defaults and keywords, then sets each field through `object.__setattr__`, which looks
# the field's slot up by name; the `make` class methods of the nodes made most often
# (per condition, name, conjunction and rule) set each slot through its own descriptor
# (`_slot_setters`, below the classes), without the rest, in about half the time.
# tests/test_dsl_ast.py checks that each `make` sets every field of its class.
_new = object.__new__


# ---------------------------------------------------------------------------
# Leaves


@dataclass(frozen=True, slots=True)
class Name:
    """An identifier as written, e.g. an input, set, action or term name."""

    text: str
    span: Span = _span_field()

    @classmethod
    def make(cls, text: str, span: Span) -> Name:
        node = _new(cls)
        _name_text(node, text)
        _name_span(node, span)
        return node


@dataclass(frozen=True, slots=True)
class Number:
    """A numeric literal. `text` is what the author wrote (kept for layout-preserving
    output); `value` is what it means."""

    value: float
    text: str = field(default="", compare=False)
    span: Span = _span_field()


# ---------------------------------------------------------------------------
# Input expressions: what an input reads from the observation vector


@dataclass(frozen=True, slots=True)
class ObsIndex:
    """`obs[i]`"""

    index: int
    span: Span = _span_field()


@dataclass(frozen=True, slots=True)
class ObsSlice:
    """`obs[a:b]` (Python slice semantics; either bound may be omitted). Only valid as
    the argument of a feature."""

    start: int | None
    stop: int | None
    span: Span = _span_field()


FeatureFunc = Literal["min", "max", "mean"]


@dataclass(frozen=True, slots=True)
class Feature:
    """`min(obs[a:b])`, `max(...)`, `mean(...)`: a reduction over a slice."""

    func: FeatureFunc
    arg: ObsSlice
    span: Span = _span_field()


@dataclass(frozen=True, slots=True)
class Abs:
    """`abs(EXPR)`"""

    arg: InputExpr
    span: Span = _span_field()


InputExpr = ObsIndex | Feature | Abs


# ---------------------------------------------------------------------------
# Declarations

MembershipKind = Literal["gaussian", "triangle", "trapezoid", "sigmoid"]

MEMBERSHIP_PARAMS: dict[str, tuple[str, ...]] = {
    "gaussian": ("center", "sigma"),
    "triangle": ("a", "b", "c"),
    "trapezoid": ("a", "b", "c", "d"),
    "sigmoid": ("center", "slope"),
}
"""The parameter names of each membership function, in positional order."""


@dataclass(frozen=True, slots=True)
class Param:
    """One argument of a membership function; `name` is set when written as a keyword
    argument (`sigma=0.07`)."""

    value: Number
    name: Name | None = None
    span: Span = _span_field()


@dataclass(frozen=True, slots=True)
class MembershipFn:
    """`gaussian(c, sigma)` and friends. `kind_span` covers the function's name."""

    kind: MembershipKind
    params: tuple[Param, ...]
    span: Span = _span_field()
    kind_span: Span = _span_field()


@dataclass(frozen=True, slots=True)
class SetDef:
    """`left = gaussian(-0.1, 0.07)` inside an input block. `learned` marks a set whose
    parameters were written back by training (`left = learned gaussian(...)`)."""

    name: Name
    mf: MembershipFn
    learned: bool = False
    comments: tuple[str, ...] = ()
    trailing_comment: str | None = None
    span: Span = _span_field()


@dataclass(frozen=True, slots=True)
class Header:
    """`knowledge NAME [for ENV_ID]`"""

    name: Name
    env: Name | None = None
    comments: tuple[str, ...] = ()
    trailing_comment: str | None = None
    span: Span = _span_field()


@dataclass(frozen=True, slots=True)
class Option:
    """`option NAME = VALUE`, a file-wide setting (e.g. `option or = max`)."""

    name: Name
    value: Name
    comments: tuple[str, ...] = ()
    trailing_comment: str | None = None
    span: Span = _span_field()


@dataclass(frozen=True, slots=True)
class Input:
    """`input NAME = EXPR in [LO, HI] { SET = MF ... }`"""

    name: Name
    expr: InputExpr
    lo: Number
    hi: Number
    sets: tuple[SetDef, ...]
    comments: tuple[str, ...] = ()
    trailing_comment: str | None = None
    span: Span = _span_field()
    end_comments: tuple[str, ...] = ()
    """Comments after the last set, before the closing brace."""


@dataclass(frozen=True, slots=True)
class OutputTerm:
    """`large = 1.0` inside an output block."""

    name: Name
    value: Number
    comments: tuple[str, ...] = ()
    trailing_comment: str | None = None
    span: Span = _span_field()


@dataclass(frozen=True, slots=True)
class OutputBlock:
    """`output { TERM = NUMBER ... default TERM }`; also the body of an action that
    declares its own terms."""

    terms: tuple[OutputTerm, ...]
    default: Name | None = None
    comments: tuple[str, ...] = ()
    trailing_comment: str | None = None
    span: Span = _span_field()
    default_comments: tuple[str, ...] = ()
    """Comments on the lines before `default TERM`."""
    default_trailing_comment: str | None = None
    """The comment at the end of the `default TERM` line."""
    end_comments: tuple[str, ...] = ()
    """Comments after the last entry, before the closing brace."""


@dataclass(frozen=True, slots=True)
class Action:
    """`action NAME = INDEX [{ own output terms }]`"""

    name: Name
    index: int
    terms: OutputBlock | None = None
    comments: tuple[str, ...] = ()
    trailing_comment: str | None = None
    span: Span = _span_field()
    index_span: Span = _span_field()


# ---------------------------------------------------------------------------
# Rules

Hedge = Literal["very", "somewhat"]


@dataclass(frozen=True, slots=True)
class Is:
    """`INPUT IS [NOT] [HEDGE ...] SET`. Hedges apply innermost-last as written:
    `very somewhat left` = very(somewhat(left))."""

    input: Name
    set: Name
    hedges: tuple[Hedge, ...] = ()
    negated: bool = False
    span: Span = _span_field()

    @classmethod
    def make(cls, input: Name, set: Name, hedges: tuple[Hedge, ...], negated: bool,
             span: Span) -> Is:  # fmt: skip
        node = _new(cls)
        _is_input(node, input)
        _is_set(node, set)
        _is_hedges(node, hedges)
        _is_negated(node, negated)
        _is_span(node, span)
        return node


@dataclass(frozen=True, slots=True)
class Not:
    """`NOT (A)`"""

    operand: Antecedent
    span: Span = _span_field()


@dataclass(frozen=True, slots=True)
class And:
    """`A AND B AND ...` (two or more operands, flattened)."""

    operands: tuple[Antecedent, ...]
    span: Span = _span_field()

    @classmethod
    def make(cls, operands: tuple[Antecedent, ...], span: Span) -> And:
        node = _new(cls)
        _and_operands(node, operands)
        _and_span(node, span)
        return node


@dataclass(frozen=True, slots=True)
class Or:
    """`A OR B OR ...` (two or more operands, flattened). AND binds tighter."""

    operands: tuple[Antecedent, ...]
    span: Span = _span_field()


Antecedent = Is | Not | And | Or


@dataclass(frozen=True, slots=True)
class Consequent:
    """`ACTION IS TERM` or the learned form `ACTION IS TERM @ VALUE`, where TERM is the
    nearest declared term and VALUE the exact learned score (it wins over the term's
    number when present)."""

    action: Name
    term: Name
    value: Number | None = None
    span: Span = _span_field()

    @classmethod
    def make(cls, action: Name, term: Name, value: Number | None, span: Span) -> Consequent:
        node = _new(cls)
        _consequent_action(node, action)
        _consequent_term(node, term)
        _consequent_value(node, value)
        _consequent_span(node, span)
        return node


@dataclass(frozen=True, slots=True)
class Rule:
    """`[rule NAME:] IF ANTECEDENT THEN CONSEQUENT [AND CONSEQUENT ...] [WITH WEIGHT]`"""

    antecedent: Antecedent
    consequents: tuple[Consequent, ...]
    name: Name | None = None
    weight: Number | None = None
    comments: tuple[str, ...] = ()
    trailing_comment: str | None = None
    span: Span = _span_field()

    @classmethod
    def make(cls, antecedent: Antecedent, consequents: tuple[Consequent, ...],
             name: Name | None, weight: Number | None, span: Span) -> Rule:  # fmt: skip
        """A rule without comments (they are attached after the parse)."""
        node = _new(cls)
        _rule_antecedent(node, antecedent)
        _rule_consequents(node, consequents)
        _rule_name(node, name)
        _rule_weight(node, weight)
        _rule_comments(node, ())
        _rule_trailing_comment(node, None)
        _rule_span(node, span)
        return node


Item = Header | Option | Input | Action | OutputBlock | Rule


@dataclass(frozen=True, slots=True)
class KnowledgeFile:
    """A whole `.kfr` file: its items in the author's order, and comments after the last
    item."""

    items: tuple[Item, ...]
    trailing_comments: tuple[str, ...] = ()
    span: Span = _span_field()

    @property
    def header(self) -> Header | None:
        return next((i for i in self.items if isinstance(i, Header)), None)

    @property
    def options(self) -> tuple[Option, ...]:
        return tuple(i for i in self.items if isinstance(i, Option))

    @property
    def inputs(self) -> tuple[Input, ...]:
        return tuple(i for i in self.items if isinstance(i, Input))

    @property
    def actions(self) -> tuple[Action, ...]:
        return tuple(i for i in self.items if isinstance(i, Action))

    @property
    def output(self) -> OutputBlock | None:
        return next((i for i in self.items if isinstance(i, OutputBlock)), None)

    @property
    def rules(self) -> tuple[Rule, ...]:
        return tuple(i for i in self.items if isinstance(i, Rule))


def _slot_setters(cls: type, *fields: str) -> tuple:
    """The `__set__` of each field's slot descriptor (for the `make` methods)."""
    return tuple(getattr(cls, f).__set__ for f in fields)


_name_text, _name_span = _slot_setters(Name, "text", "span")
_is_input, _is_set, _is_hedges, _is_negated, _is_span = _slot_setters(
    Is, "input", "set", "hedges", "negated", "span")
_and_operands, _and_span = _slot_setters(And, "operands", "span")
_consequent_action, _consequent_term, _consequent_value, _consequent_span = _slot_setters(
    Consequent, "action", "term", "value", "span")
(_rule_antecedent, _rule_consequents, _rule_name, _rule_weight, _rule_comments,
 _rule_trailing_comment, _rule_span) = _slot_setters(
    Rule, "antecedent", "consequents", "name", "weight", "comments", "trailing_comment", "span")


def rule_label(rule: Rule, index: int) -> str:
    """How a rule is named in messages and exports: its own name, or `#k` where k is its
    0-based position among the file's rules (the column of θ it owns)."""
    return rule.name.text if rule.name is not None else f"#{index}"
