"""Grammar productions → AST nodes: the Lark transformer of grammar/kfr.lark.

One method per production (or alias) of the grammar, children in, node out, called by
Lark's LALR parser as it reduces (`transformer=` at construction), so no parse tree is
ever built. Spans come from the tokens each method receives.

The few things a production can get wrong beyond the grammar (a malformed number, an
integer that is not one, a second `default`, a condition nested too deeply) are
recorded in the `ParseState` of the parse under way. That state lives in a context
variable, set by `parser.parse_syntax` around each parse, so one Builder (bound into
the one Lark parser) serves parses in any number of threads.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from contextvars import ContextVar
from typing import Any

from kfdqn.dsl.ast import (
    Abs,
    Action,
    And,
    Consequent,
    Feature,
    Header,
    Input,
    Is,
    KnowledgeFile,
    MembershipFn,
    Name,
    Not,
    Number,
    ObsIndex,
    ObsSlice,
    Option,
    Or,
    OutputBlock,
    OutputTerm,
    Param,
    Rule,
    SetDef,
    Span,
)
from kfdqn.dsl.codes import declare
from kfdqn.dsl.diagnostics import Diagnostic, Note

KFR003 = declare("KFR003", "error", "malformed number")
KFR004 = declare("KFR004", "error", "expression nested too deeply")
KFR006 = declare("KFR006", "error", "an integer (of at most 9 digits) is required here")
KFR105 = declare("KFR105", "error", "duplicate name")

MAX_NESTING = 100
"""Deepest nesting of NOT / AND / OR / parentheses a condition may have. Deeper
conditions are refused with KFR004 (the checks and the printer walk the tree
recursively, and no person writes conditions this deep)."""

_NUMBER_RE = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")
_INT_RE = re.compile(r"[+-]?[0-9]+\Z")


class TooDeep(Exception):
    """A condition nested more than MAX_NESTING levels: the parse stops there."""

    def __init__(self, span: Span) -> None:
        super().__init__("too deep")
        self.span = span


class ParseState:
    """What one parse collects besides the tree: diagnostics, and the nesting depth of
    each compound condition built so far (by id; `keep` holds the nodes so that no id
    is reused while the parse runs)."""

    def __init__(self, filename: str) -> None:
        self.filename = filename
        self.diagnostics: list[Diagnostic] = []
        self.depth: dict[int, int] = {}
        self.keep: list[Any] = []


current: ContextVar[ParseState] = ContextVar("kfr_parse_state")


# `Span` is a named tuple: made straight from its items, a span skips the argument
# handling of the generated `Span.__new__` (the hottest constructor of a parse). The
# nodes made once or more per rule are made by their `make` (see kfdqn/dsl/ast.py).
_tuple_new = tuple.__new__
_make_name = Name.make
_make_is = Is.make
_make_consequent = Consequent.make
_make_rule = Rule.make
_make_and = And.make


def tok_span(tok: Any) -> Span:
    """The span of a Lark token."""
    return _tuple_new(Span, (tok.line, tok.column, tok.end_line, tok.end_column,
                             tok.start_pos, tok.end_pos))  # fmt: skip


def join(first: Span, last: Span) -> Span:
    """From the start of `first` to the end of `last`."""
    return _tuple_new(Span, (first[0], first[1], last[2], last[3], first[4], last[5]))


def _name(tok: Any) -> Name:
    # `tok.value` is the matched text as a plain str: no copy of it is made
    return _make_name(tok.value, tok_span(tok))


def _error(code: str, message: str, span: Span, help: str | None = None) -> None:
    state = current.get()
    state.diagnostics.append(Diagnostic.make(code, message, span, state.filename, help))


def _number(tok: Any) -> Number:
    text = tok.value
    span = tok_span(tok)
    if not _NUMBER_RE.match(text):
        _error(KFR003, f"malformed number '{text}'", span,
               "write a decimal like -0.25, 3 or 1.5e-3")  # fmt: skip
        return Number(float("nan"), text, span)
    return Number(float(text), text, span)


def _int(tok: Any, what: str) -> int:
    text = tok.value
    if _INT_RE.match(text) and len(text.lstrip("+-")) > 9:
        _error(KFR006, f"{what} {text[:20]}… is too large", tok_span(tok),
               "indices have at most 9 digits")  # fmt: skip
        return 0
    if not _INT_RE.match(text):
        if _NUMBER_RE.match(text):
            _error(KFR006, f"{what} must be an integer, not '{text}'", tok_span(tok))
        else:
            _error(KFR003, f"malformed number '{text}'", tok_span(tok))
        return 0
    return int(text)


def _nested(node: Any, operands: Sequence[Any]) -> Any:
    """Record the depth of a compound condition; TooDeep past MAX_NESTING."""
    state = current.get()
    depths = state.depth
    deepest = 1  # a plain condition (`x IS s`) is one level
    for o in operands:
        d = depths.get(id(o), 1)
        if d > deepest:
            deepest = d
    depth = 1 + deepest
    if depth > MAX_NESTING:
        raise TooDeep(node.span)
    state.depth[id(node)] = depth
    state.keep.append(node)
    return node


class Builder:
    """The transformer: one method per production of grammar/kfr.lark."""

    # ---------------------------------------------------------------- file
    def start(self, c: list) -> KnowledgeFile:
        # [items]
        return KnowledgeFile(tuple(c[0]) if c else ())

    def first_item(self, c: list) -> list:
        # item: the list of the file's items, begun
        return c

    def next_item(self, c: list) -> list:
        # items item: one more item on the list
        items: list = c[0]
        items.append(c[1])
        return items

    def header(self, c: list) -> Header:
        # KNOWLEDGE NAME [FOR ENV_ID]
        name = _name(c[1])
        env = _name(c[3]) if len(c) > 2 else None
        last = env.span if env is not None else name.span
        return Header(name, env, span=join(tok_span(c[0]), last))

    def option(self, c: list) -> Option:
        # OPTION NAME NAME
        value = _name(c[2])
        return Option(_name(c[1]), value, span=join(tok_span(c[0]), value.span))

    # ---------------------------------------------------------------- inputs
    def input(self, c: list) -> Input:
        # INPUT NAME expr IN NUMBER NUMBER RSQB LBRACE set_def* RBRACE
        return Input(_name(c[1]), c[2], _number(c[4]), _number(c[5]), tuple(c[8:-1]),
                     span=join(tok_span(c[0]), tok_span(c[-1])))  # fmt: skip

    def obs_index(self, c: list) -> ObsIndex:
        # OBS NUMBER RSQB
        return ObsIndex(_int(c[1], "an observation index"), join(tok_span(c[0]), tok_span(c[2])))

    def obs_slice(self, c: list) -> ObsSlice:
        # OBS [NUMBER] COLON [NUMBER] RSQB
        bounds: list[int | None] = [None, None]
        slot = 0
        for tok in c[1:-1]:
            if tok.type == "COLON":
                slot = 1
            else:
                bounds[slot] = _int(tok, "a slice bound")
        return ObsSlice(bounds[0], bounds[1], join(tok_span(c[0]), tok_span(c[-1])))

    def feature(self, c: list) -> Feature:
        # (MIN | MAX | MEAN) LPAR obs_slice RPAR
        return Feature(c[0].value.lower(), c[2], join(tok_span(c[0]), tok_span(c[3])))  # type: ignore[arg-type]

    def abs_expr(self, c: list) -> Abs:
        # ABS LPAR expr RPAR
        return Abs(c[2], join(tok_span(c[0]), tok_span(c[3])))

    def set_def(self, c: list) -> SetDef:
        # NAME [LEARNED] NAME LPAR param* RPAR
        learned = c[1].type == "LEARNED"
        kind_tok = c[2] if learned else c[1]
        params = tuple(c[4:-1] if learned else c[3:-1])
        kind_span = tok_span(kind_tok)
        mf = MembershipFn(
            kind_tok.value.lower(),  # type: ignore[arg-type]  # unknown kinds: KFR007
            params,
            join(kind_span, tok_span(c[-1])),
            kind_span,
        )
        name = _name(c[0])
        return SetDef(name, mf, learned, span=join(name.span, mf.span))

    def param(self, c: list) -> Param:
        # NUMBER | NAME NUMBER
        if len(c) == 1:
            value = _number(c[0])
            return Param(value, None, value.span)
        name = _name(c[0])
        value = _number(c[1])
        return Param(value, name, join(name.span, value.span))

    # ---------------------------------------------------------------- actions, output
    def action(self, c: list) -> Action:
        # ACTION NAME NUMBER [term_block]
        index_span = tok_span(c[2])
        index = _int(c[2], "an action index")
        block = c[3] if len(c) > 3 else None
        end = block.span if block is not None else index_span
        return Action(_name(c[1]), index, block, span=join(tok_span(c[0]), end),
                      index_span=index_span)  # fmt: skip

    def output(self, c: list) -> OutputBlock:
        # OUTPUT term_block
        block: OutputBlock = c[1]
        return dataclasses.replace(block, span=join(tok_span(c[0]), block.span))

    def term_block(self, c: list) -> OutputBlock:
        # LBRACE (term | default)* RBRACE
        terms: list[OutputTerm] = []
        default: Name | None = None
        for entry in c[1:-1]:
            if isinstance(entry, OutputTerm):
                terms.append(entry)
            elif default is None:
                default = entry
            else:
                state = current.get()
                state.diagnostics.append(
                    Diagnostic.make(
                        KFR105,
                        "the default term is given twice",
                        entry.span,
                        state.filename,
                        "keep one `default TERM` line",
                        [Note("first given here", default.span)],
                    )
                )
        return OutputBlock(tuple(terms), default, span=join(tok_span(c[0]), tok_span(c[-1])))

    def term(self, c: list) -> OutputTerm:
        # NAME NUMBER
        name = _name(c[0])
        value = _number(c[1])
        return OutputTerm(name, value, span=join(name.span, value.span))

    def default(self, c: list) -> Name:
        # DEFAULT NAME: the Name spans only the term name
        return _name(c[1])

    # ---------------------------------------------------------------- rules
    def rule(self, c: list) -> Rule:
        # [RULE NAME COLON] IF antecedent THEN consequent+ [WITH NUMBER]
        first = tok_span(c[0])  # where the rule starts: RULE, or IF
        name = None
        if c[0].type == "RULE":
            name = _name(c[1])
            c = c[3:]
        weight = None
        if type(c[-1]) is not Consequent:  # WITH NUMBER
            weight = _number(c[-1])
            consequents = tuple(c[3:-2])
            last = weight.span
        else:
            consequents = tuple(c[3:])
            last = consequents[-1].span
        return _make_rule(c[1], consequents, name, weight, join(first, last))

    def first_operands(self, c: list) -> list:
        # operand AND operand (or OR): the operands of an AND (an OR), begun
        del c[1]
        return c

    def next_operand(self, c: list) -> list:
        # operands AND operand (or OR): one more operand on the list
        operands: list = c[0]
        operands.append(c[2])
        return operands

    def or_expr(self, c: list) -> Or:
        # the operands of an OR, all read
        operands = c[0]
        return _nested(Or(tuple(operands), join(operands[0].span, operands[-1].span)), operands)

    def and_expr(self, c: list) -> And:
        # the operands of an AND, all read
        operands = c[0]
        return _nested(_make_and(tuple(operands), join(operands[0].span, operands[-1].span)),
                       operands)  # fmt: skip

    def negation(self, c: list) -> Not:
        # NOT not_expr
        return _nested(Not(c[1], join(tok_span(c[0]), c[1].span)), [c[1]])

    def paren(self, c: list) -> Any:
        # LPAR or_expr RPAR: the inner node with the parentheses in its span
        inner = c[1]
        node = dataclasses.replace(inner, span=join(tok_span(c[0]), tok_span(c[2])))
        state = current.get()
        if id(inner) in state.depth:  # parentheses add no level of their own
            state.depth[id(node)] = state.depth[id(inner)]
            state.keep.append(node)
        return node

    def is_expr(self, c: list) -> Is:
        # NAME IS [NOT] (VERY | SOMEWHAT)* NAME
        negated = False
        hedges: tuple[str, ...] = ()
        if len(c) > 3:
            words = []
            for tok in c[2:-1]:
                if tok.type == "NOT":
                    negated = True
                else:
                    words.append(tok.value.lower())
            hedges = tuple(words)
        # the spans made here, not by tok_span and join: this runs once per condition
        a, b = c[0], c[-1]
        first = _tuple_new(Span, (a.line, a.column, a.end_line, a.end_column,
                                  a.start_pos, a.end_pos))  # fmt: skip
        last = _tuple_new(Span, (b.line, b.column, b.end_line, b.end_column,
                                 b.start_pos, b.end_pos))  # fmt: skip
        whole = _tuple_new(Span, (a.line, a.column, b.end_line, b.end_column,
                                  a.start_pos, b.end_pos))  # fmt: skip
        return _make_is(_make_name(a.value, first), _make_name(b.value, last),
                        hedges, negated, whole)  # type: ignore[arg-type]  # fmt: skip

    def consequent(self, c: list) -> Consequent:
        # NAME IS NAME [NUMBER]
        action = _name(c[0])
        term = _name(c[2])
        value = _number(c[3]) if len(c) > 3 else None
        last = value.span if value is not None else term.span
        return _make_consequent(action, term, value, join(action.span, last))
