"""Text → AST. Lark's LALR parser is built once; its errors become diagnostics.

The tree is built while parsing (an embedded transformer), so no Lark parse tree is
ever materialised: that keeps a 10,000-rule file well inside the lint time budget.
Spans come from the tokens each callback receives. Comments are collected by a lexer
callback and attached to the nodes afterwards (`_attach_comments`), so the printer can
put them back where the author had them.

Library code: nothing here prints, exits or raises for bad input; `parse_syntax`
returns the tree (or None) and the diagnostics.
"""

from __future__ import annotations

import bisect
import dataclasses
import gc
import re
import threading
from collections.abc import Sequence
from typing import Any

from kfdqn.dsl import fastpath
from kfdqn.dsl.ast import (
    Abs,
    Action,
    And,
    Consequent,
    Feature,
    Header,
    Input,
    Is,
    Item,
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
from kfdqn.dsl.diagnostics import Diagnostic, Note
from kfdqn.dsl.grammar import grammar_text
from kfdqn.dsl.source import LineIndex, strip_bom

MAX_NESTING = 100
"""Deepest nesting of NOT / AND / OR / parentheses a condition may have. Deeper
conditions are refused with KFR004 (the checks and the printer walk the tree
recursively, and no person writes conditions this deep)."""

_NUMBER_RE = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")
_INT_RE = re.compile(r"[+-]?[0-9]+\Z")


_object_new = object.__new__


def _tok_span(tok: Any) -> Span:
    return _span(tok.line, tok.column, tok.end_line, tok.end_column, tok.start_pos, tok.end_pos)


def _join(first: Span, last: Span) -> Span:
    return _span(first.line, first.column, last.end_line, last.end_column, first.start, last.end)


def _span_of(x: Any) -> Span:
    return x.span if hasattr(x, "span") else _tok_span(x)


_CONDITION_RE = fastpath.CONDITION_RE
_CONSEQUENT_RE = fastpath.CONSEQUENT_RE
_RULE_HEAD_RE = fastpath.RULE_HEAD_RE
_PLAIN_RULE_RE = fastpath.PLAIN_RULE_RE
_WORD_RE = re.compile(r"[^\s:@]+|[:@]")  # the words of a one-line plain rule
_HEDGES = frozenset({"very", "somewhat"})
WORD_SCAN = True
"""Split one-line plain rules by walking their words (False: by the fast-path regexes;
the two give the same trees, which a test checks)."""


class _Locator:
    """Spans of parts of one token, by offsets into its text."""

    __slots__ = ("line", "column", "pos", "newlines")

    def __init__(self, tok: Any) -> None:
        self.line, self.column, self.pos = tok.line, tok.column, tok.start_pos
        self.newlines: list[int] | None = None
        if tok.line != tok.end_line:
            text = str(tok)
            self.newlines = [i for i, ch in enumerate(text) if ch == "\n"]

    def where(self, offset: int) -> tuple[int, int]:
        if self.newlines is None:
            return self.line, self.column + offset
        k = bisect.bisect_left(self.newlines, offset)
        if k == 0:
            return self.line, self.column + offset
        return self.line + k, offset - self.newlines[k - 1]

    def span(self, a: int, b: int) -> Span:
        if self.newlines is None:
            line, column, pos = self.line, self.column, self.pos
            return _span(line, column + a, line, column + b, pos + a, pos + b)
        line, column = self.where(a)
        end_line, end_column = self.where(b)
        return _span(line, column, end_line, end_column, self.pos + a, self.pos + b)


def _fast_constructor(cls: type, names: tuple[str, ...]) -> Any:
    """A constructor taking every field positionally that fills the instance dict
    directly, skipping the frozen dataclass's per-field __setattr__ (three times faster;
    this is the parser's hot path on big files). The result is an ordinary instance.
    Falls back to the class itself if its fields ever differ from `names`."""
    if tuple(f.name for f in dataclasses.fields(cls)) != names:
        return cls
    args = ", ".join(names)
    body = "".join(f"    d[{n!r}] = {n}\n" for n in names)
    source = (
        f"def make({args}):\n    node = new(cls)\n    d = node.__dict__\n{body}    return node\n"
    )
    scope: dict[str, Any] = {"new": _object_new, "cls": cls}
    exec(source, scope)  # noqa: S102 - generated from the dataclass's own field names
    return scope["make"]


_span = _fast_constructor(Span, ("line", "column", "end_line", "end_column", "start", "end"))
_make_name = _fast_constructor(Name, ("text", "span"))
_make_and = _fast_constructor(And, ("operands", "span"))
_make_is = _fast_constructor(Is, ("input", "set", "hedges", "negated", "span"))
_make_consequent = _fast_constructor(Consequent, ("action", "term", "value", "span"))
_make_rule = _fast_constructor(
    Rule,
    ("antecedent", "consequents", "name", "weight", "comments", "trailing_comment", "span"),
)


def _conditions(at: _Locator, text: str, a: int, b: int) -> Is | And:
    """The conditions of a plain conjunction in text[a:b]: one Is, or their And."""
    if at.newlines is None:
        conditions = _conditions_one_line(at, text, a, b)
    else:
        conditions = [_condition(at, m) for m in _CONDITION_RE.finditer(text, a, b)]
    if len(conditions) == 1:
        return conditions[0]
    first, last = conditions[0].span, conditions[-1].span
    return _make_and(tuple(conditions), _join(first, last))


def _conditions_one_line(at: _Locator, text: str, a: int, b: int) -> list[Is]:
    """`_condition` for every match, inlined for a one-line token (the hot loop of a
    big file: positions are plain offsets from the token's start)."""
    line, col, pos = at.line, at.column, at.pos
    out = []
    for m in _CONDITION_RE.finditer(text, a, b):
        (s0, e0), (s1, e1), _, (s3, e3), (s4, e4) = m.regs
        out.append(
            _make_is(
                _make_name(text[s1:e1], _span(line, col + s1, line, col + e1, pos + s1, pos + e1)),
                _make_name(text[s4:e4], _span(line, col + s4, line, col + e4, pos + s4, pos + e4)),
                tuple(h.lower() for h in text[s3:e3].split()) if e3 > s3 else (),
                m.start(2) >= 0,
                _span(line, col + s0, line, col + e0, pos + s0, pos + e0),
            )
        )
    return out


def _condition(at: _Locator, m: re.Match) -> Is:
    hedges = tuple(h.lower() for h in m.group(3).split()) if m.group(3) else ()
    s1, e1 = m.span(1)
    s4, e4 = m.span(4)
    s0, e0 = m.span()
    return _make_is(
        _make_name(m.group(1), at.span(s1, e1)),
        _make_name(m.group(4), at.span(s4, e4)),
        hedges,
        m.group(2) is not None,
        at.span(s0, e0),
    )


class _TooDeep(Exception):
    def __init__(self, span: Span) -> None:
        super().__init__("too deep")
        self.span = span


class _Builder:
    """The embedded transformer: one method per grammar rule, children in, AST out.
    Per-parse state (diagnostics, brace positions, nesting depths) is reset by
    `begin`; parses are serialised by a lock because the Lark parser holds this one
    instance."""

    def begin(self, filename: str) -> None:
        self.filename = filename
        self.diagnostics: list[Diagnostic] = []
        self.comments: list[Any] = []
        # id(node) → (line of its opening brace, offset just after it)
        self.braces: dict[int, tuple[int, int]] = {}
        self.depth: dict[int, int] = {}
        self.keep: list[Any] = []  # keeps nodes alive so their ids stay unique
        self.rule_starts: dict[int, Span] = {}  # id(rule name) → span of `rule`

    def collect_comment(self, tok: Any) -> Any:
        self.comments.append(tok)
        return tok

    # ---------------------------------------------------------------- leaves
    def _error(self, code: str, message: str, span: Span, help: str | None = None) -> None:
        self.diagnostics.append(Diagnostic.make(code, message, span, self.filename, help))

    def _number(self, tok: Any) -> Number:
        return self._number_text(str(tok), _tok_span(tok))

    def _number_text(self, text: str, span: Span) -> Number:
        if not _NUMBER_RE.match(text):
            self._error(
                "KFR003",
                f"malformed number '{text}'",
                span,
                "write a decimal like -0.25, 3 or 1.5e-3",
            )
            return Number(float("nan"), text, span)
        return Number(float(text), text, span)

    def _int(self, tok: Any, what: str) -> int:
        text = str(tok)
        if _INT_RE.match(text) and len(text.lstrip("+-")) > 9:
            self._error("KFR006", f"{what} {text[:20]}… is too large", _tok_span(tok),
                        "indices have at most 9 digits")  # fmt: skip
            return 0
        if not _INT_RE.match(text):
            if _NUMBER_RE.match(text):
                self._error("KFR006", f"{what} must be an integer, not '{text}'", _tok_span(tok))
            else:
                self._error("KFR003", f"malformed number '{text}'", _tok_span(tok))
            return 0
        return int(text)

    @staticmethod
    def _name(tok: Any) -> Name:
        return Name(str(tok), _tok_span(tok))

    # ---------------------------------------------------------------- file
    def start(self, children: list) -> KnowledgeFile:
        return KnowledgeFile(tuple(children))

    def header(self, c: list) -> Header:
        env = self._name(c[3]) if len(c) > 2 else None
        return Header(self._name(c[1]), env, span=_join(_tok_span(c[0]), _span_of(c[-1])))

    def option(self, c: list) -> Option:
        return Option(
            self._name(c[1]), self._name(c[2]), span=_join(_tok_span(c[0]), _tok_span(c[2]))
        )

    # ---------------------------------------------------------------- inputs
    def input(self, c: list) -> Input:
        # INPUT NAME expr IN NUMBER NUMBER RSQB LBRACE set_def* RBRACE
        lbrace, rbrace = c[7], c[-1]
        node = Input(
            self._name(c[1]),
            c[2],
            self._number(c[4]),
            self._number(c[5]),
            tuple(c[8:-1]),
            span=_join(_tok_span(c[0]), _tok_span(rbrace)),
        )
        self.braces[id(node)] = (lbrace.line, lbrace.end_pos)
        self.keep.append(node)
        return node

    def obs_index(self, c: list) -> ObsIndex:
        return ObsIndex(
            self._int(c[1], "an observation index"), _join(_tok_span(c[0]), _tok_span(c[2]))
        )

    def obs_slice(self, c: list) -> ObsSlice:
        bounds: list[int | None] = [None, None]
        slot = 0
        for tok in c[1:-1]:
            if tok.type == "COLON":
                slot = 1
            else:
                bounds[slot] = self._int(tok, "a slice bound")
        return ObsSlice(bounds[0], bounds[1], _join(_tok_span(c[0]), _tok_span(c[-1])))

    def feature(self, c: list) -> Feature:
        return Feature(str(c[0]).lower(), c[2], _join(_tok_span(c[0]), _tok_span(c[3])))  # type: ignore[arg-type]

    def abs_expr(self, c: list) -> Abs:
        return Abs(c[2], _join(_tok_span(c[0]), _tok_span(c[3])))

    def set_def(self, c: list) -> SetDef:
        # NAME [LEARNED] NAME LPAR param* RPAR
        learned = c[1].type == "LEARNED"
        kind_tok = c[2] if learned else c[1]
        params = tuple(c[4:-1] if learned else c[3:-1])
        mf = MembershipFn(
            str(kind_tok).lower(),  # type: ignore[arg-type]  # unknown kinds: KFR007
            params,
            _join(_tok_span(kind_tok), _tok_span(c[-1])),
            _tok_span(kind_tok),
        )
        return SetDef(self._name(c[0]), mf, learned, span=_join(_tok_span(c[0]), mf.span))

    def param(self, c: list) -> Param:
        if len(c) == 1:
            value = self._number(c[0])
            return Param(value, None, value.span)
        value = self._number(c[1])
        return Param(value, self._name(c[0]), _join(_tok_span(c[0]), value.span))

    # ---------------------------------------------------------------- actions, output
    def action(self, c: list) -> Action:
        index_span = _tok_span(c[2])
        index = self._int(c[2], "an action index")
        block = c[3] if len(c) > 3 else None
        terms = None
        end = index_span
        if block is not None:
            terms, end = block, block.span
        node = Action(
            self._name(c[1]), index, terms, span=_join(_tok_span(c[0]), end), index_span=index_span
        )
        if block is not None:
            self.braces[id(node)] = self.braces[id(block)]
            self.keep.append(node)
        return node

    def output(self, c: list) -> OutputBlock:
        block: OutputBlock = c[1]
        node = dataclasses.replace(block, span=_join(_tok_span(c[0]), block.span))
        self.braces[id(node)] = self.braces[id(block)]
        self.keep.append(node)
        return node

    def term_block(self, c: list) -> OutputBlock:
        lbrace, rbrace = c[0], c[-1]
        terms: list[OutputTerm] = []
        default: Name | None = None
        for entry in c[1:-1]:
            if isinstance(entry, OutputTerm):
                terms.append(entry)
            elif default is None:
                default = entry
            else:
                self.diagnostics.append(
                    Diagnostic.make(
                        "KFR105",
                        "the default term is given twice",
                        entry.span,
                        self.filename,
                        "keep one `default TERM` line",
                        [Note("first given here", default.span)],
                    )
                )
        node = OutputBlock(tuple(terms), default, span=_join(_tok_span(lbrace), _tok_span(rbrace)))
        self.braces[id(node)] = (lbrace.line, lbrace.end_pos)
        self.keep.append(node)
        return node

    def term(self, c: list) -> OutputTerm:
        value = self._number(c[1])
        return OutputTerm(self._name(c[0]), value, span=_join(_tok_span(c[0]), value.span))

    def default(self, c: list) -> Name:
        # The default's Name spans only the term name; the keyword's position is kept
        # for comment placement via the Name's span (same line).
        return self._name(c[1])

    # ---------------------------------------------------------------- rules
    def rule(self, c: list) -> Rule:
        i = 0
        name = None
        if isinstance(c[0], Name):
            name = c[0]
            i = 1
        first = name.span if name is not None else _tok_span(c[0])
        if name is not None:
            first = self.rule_starts.pop(id(name), first)
        antecedent = c[i + 1]
        consequents: tuple[Consequent, ...] = c[i + 3]
        weight = self._number(c[i + 5]) if len(c) > i + 4 else None
        last = weight.span if weight is not None else consequents[-1].span
        return Rule(antecedent, consequents, name, weight, span=_join(first, last))

    def rule_head(self, c: list) -> Name:
        if len(c) == 1:  # RULE_HEAD: "rule NAME :" as one token
            tok = c[0]
            m = _RULE_HEAD_RE.match(str(tok))
            assert m is not None
            name = Name(m.group(1), _Locator(tok).span(*m.span(1)))
        else:
            tok = c[0]
            name = self._name(c[1])
        self.rule_starts[id(name)] = _tok_span(tok)
        self.keep.append(name)
        return name

    def conjunction(self, c: list) -> Is | And:
        tok = c[0]
        return _conditions(_Locator(tok), str(tok), 0, len(tok))

    def consequents(self, c: list) -> tuple[Consequent, ...]:
        if isinstance(c[0], Consequent):
            return tuple(c)
        tok = c[0]
        return self._consequents(_Locator(tok), str(tok), 0, len(tok))

    def _consequents(self, at: _Locator, text: str, a: int, b: int) -> tuple[Consequent, ...]:
        if at.newlines is None:
            fast = self._consequents_one_line(at, text, a, b)
            if fast is not None:
                return fast
        out = []
        for m in _CONSEQUENT_RE.finditer(text, a, b):
            value = None
            if m.group(3) is not None:
                value = self._number_text(m.group(3), at.span(*m.span(3)))
            out.append(
                _make_consequent(
                    _make_name(m.group(1), at.span(*m.span(1))),
                    _make_name(m.group(2), at.span(*m.span(2))),
                    value,
                    at.span(*m.span()),
                )
            )
        return tuple(out)

    def _consequents_one_line(
        self, at: _Locator, text: str, a: int, b: int
    ) -> tuple[Consequent, ...] | None:
        """`_consequents` inlined for a one-line token without `@` values (the common
        case); None to take the general path."""
        line, col, pos = at.line, at.column, at.pos
        out = []
        for m in _CONSEQUENT_RE.finditer(text, a, b):
            (s0, e0), (s1, e1), (s2, e2), (s3, _) = m.regs
            if s3 >= 0:
                return None
            out.append(
                _make_consequent(
                    _make_name(
                        text[s1:e1], _span(line, col + s1, line, col + e1, pos + s1, pos + e1)
                    ),
                    _make_name(
                        text[s2:e2], _span(line, col + s2, line, col + e2, pos + s2, pos + e2)
                    ),
                    None,
                    _span(line, col + s0, line, col + e0, pos + s0, pos + e0),
                )
            )
        return tuple(out)

    def plain_rule(self, c: list) -> Rule:
        """A whole plain rule lexed as one token (see fastpath.PLAIN_RULE)."""
        tok = c[0]
        text = str(tok)
        if WORD_SCAN and tok.line == tok.end_line:
            return self._plain_rule_words(tok, text)
        m = _PLAIN_RULE_RE.match(text)
        assert m is not None
        at = _Locator(tok)
        name = _make_name(m.group(1), at.span(*m.span(1))) if m.group(1) is not None else None
        antecedent = _conditions(at, text, *m.span(2))
        consequents = self._consequents(at, text, *m.span(3))
        weight = None
        if m.group(4) is not None:
            weight = self._number_text(m.group(4), at.span(*m.span(4)))
        return _make_rule(antecedent, consequents, name, weight, (), None, at.span(0, len(text)))

    def _plain_rule_words(self, tok: Any, text: str) -> Rule:
        """`plain_rule` for a one-line token, by walking its words: the lexer has already
        checked the token against PLAIN_RULE, so its words come in the grammar's order
        and no name among them is a reserved word (the hot path of a big file)."""
        line, col, pos = tok.line, tok.column, tok.start_pos
        spans = [m.span() for m in _WORD_RE.finditer(text)]
        words = [text[a:b] for a, b in spans]
        lower = [w.lower() for w in words]

        def name_at(k: int) -> Name:
            a, b = spans[k]
            return _make_name(words[k], _span(line, col + a, line, col + b, pos + a, pos + b))

        def span_of(k: int, j: int) -> Span:
            a, b = spans[k][0], spans[j][1]
            return _span(line, col + a, line, col + b, pos + a, pos + b)

        i, n = 0, len(words)
        name = None
        if lower[0] == "rule":
            name = name_at(1)
            i = 3  # rule NAME :
        i += 1  # IF
        conditions = []
        while True:
            first = i
            input_name = name_at(i)
            i += 2  # INPUT IS
            negated = lower[i] == "not"
            if negated:
                i += 1
            hedges = []
            while lower[i] in _HEDGES:
                hedges.append(lower[i])
                i += 1
            conditions.append(
                _make_is(input_name, name_at(i), tuple(hedges), negated, span_of(first, i))
            )
            i += 1
            if lower[i] == "and":
                i += 1
                continue
            break  # THEN
        i += 1
        consequents = []
        while True:
            first = i
            action, term = name_at(i), name_at(i + 2)
            i += 3
            value = None
            if i < n and words[i] == "@":
                a, b = spans[i + 1]
                value = self._number_text(
                    words[i + 1], _span(line, col + a, line, col + b, pos + a, pos + b)
                )
                i += 2
            consequents.append(_make_consequent(action, term, value, span_of(first, i - 1)))
            if i < n and lower[i] == "and":
                i += 1
                continue
            break
        weight = None
        if i < n and lower[i] == "with":
            a, b = spans[i + 1]
            weight = self._number_text(
                words[i + 1], _span(line, col + a, line, col + b, pos + a, pos + b)
            )
        if len(conditions) == 1:
            antecedent: Is | And = conditions[0]
        else:
            antecedent = _make_and(
                tuple(conditions), _join(conditions[0].span, conditions[-1].span)
            )
        return _make_rule(antecedent, tuple(consequents), name, weight, (), None, span_of(0, n - 1))

    def _nested(self, node: Any, operands: Sequence[Any]) -> Any:
        depth = 1 + max(self.depth.get(id(o), 1) for o in operands)
        if depth > MAX_NESTING:
            raise _TooDeep(node.span)
        self.depth[id(node)] = depth
        self.keep.append(node)
        return node

    def or_expr(self, c: list) -> Or:
        return self._nested(Or(tuple(c), _join(c[0].span, c[-1].span)), c)

    def and_expr(self, c: list) -> And:
        return self._nested(And(tuple(c), _join(c[0].span, c[-1].span)), c)

    def negation(self, c: list) -> Not:
        return self._nested(Not(c[1], _join(_tok_span(c[0]), c[1].span)), [c[1]])

    def paren(self, c: list) -> Any:
        inner = c[1]
        node = dataclasses.replace(inner, span=_join(_tok_span(c[0]), _tok_span(c[2])))
        if id(inner) in self.depth:  # parentheses add no level of their own
            self.depth[id(node)] = self.depth[id(inner)]
            self.keep.append(node)
        return node

    def is_expr(self, c: list) -> Is:
        if len(c) == 1:  # CONDITION: a whole plain condition as one token
            m = _CONDITION_RE.match(str(c[0]))
            assert m is not None
            return _condition(_Locator(c[0]), m)
        negated = False
        hedges: list[str] = []
        for tok in c[2:-1]:
            if tok.type == "NOT":
                negated = True
            else:
                hedges.append(str(tok).lower())
        return Is(
            self._name(c[0]),
            self._name(c[-1]),
            tuple(hedges),  # type: ignore[arg-type]
            negated,
            _join(_tok_span(c[0]), _tok_span(c[-1])),
        )

    def consequent(self, c: list) -> Consequent:
        value = self._number(c[3]) if len(c) > 3 else None
        last = value.span if value is not None else _tok_span(c[2])
        return Consequent(self._name(c[0]), self._name(c[2]), value, _join(_tok_span(c[0]), last))


# ---------------------------------------------------------------------------
# The parser, built once

_lock = threading.Lock()
_builder = _Builder()
_parser: Any = None


def _cache_file() -> str | None:
    """Where Lark may keep its analysed grammar between runs (saves ~0.1 s per lint):
    a per-user cache folder, keyed by the grammar's hash and Lark's version. None when
    there is no writable place (then the grammar is analysed every time)."""
    import hashlib
    import os

    import lark

    if os.environ.get("KFDQN_NO_GRAMMAR_CACHE"):
        return None
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    folder = os.path.join(base, "kfdqn")
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError:
        return None
    if not os.access(folder, os.W_OK):
        return None
    digest = hashlib.sha256(grammar_text().encode("utf-8")).hexdigest()[:16]
    return os.path.join(folder, f"kfr-{digest}-lark{lark.__version__}.cache")


def _get_parser() -> Any:
    global _parser
    if _parser is None:
        from lark import Lark

        options = dict(
            parser="lalr",
            lexer="contextual",
            transformer=_builder,
            lexer_callbacks={"COMMENT": _builder.collect_comment},
            maybe_placeholders=False,
        )
        cache = _cache_file()
        try:
            _parser = Lark(grammar_text(), cache=cache or False, **options)
        except Exception:  # a stale or broken cache file: analyse the grammar afresh
            _parser = Lark(grammar_text(), **options)
    return _parser


# Friendly names of terminals in "expected …" messages.
_TERMINAL_NAMES = {
    "NAME": "a name",
    "NUMBER": "a number",
    "ENV_ID": "an env id",
    "LBRACE": "'{'",
    "RBRACE": "'}'",
    "_EQ": "'='",
    "_COMMA": "','",
    "COLON": "':'",
    "_AT": "'@'",
    "_LSQB": "'['",
    "RSQB": "']'",
    "LPAR": "'('",
    "RPAR": "')'",
    "_AND": "AND",
    "_OR": "OR",
    "$END": "end of file",
    "CONDITION": "a condition (INPUT IS SET)",
    "CONJUNCTION": "a condition (INPUT IS SET)",
    "CONSEQUENTS": "a consequent (ACTION IS TERM)",
}
_LOWER_KEYWORDS = {
    "KNOWLEDGE", "FOR", "OPTION", "INPUT", "IN", "OBS", "MIN", "MAX", "MEAN", "ABS",
    "LEARNED", "ACTION", "OUTPUT", "DEFAULT", "RULE", "VERY", "SOMEWHAT",
}  # fmt: skip
_ITEM_STARTS = {"KNOWLEDGE", "OPTION", "INPUT", "ACTION", "OUTPUT", "RULE", "IF",
                "PLAIN_RULE", "RULE_HEAD"}  # fmt: skip
_LAST_WORD_RE = re.compile(r"(?<![A-Za-z0-9_])([A-Za-z_][A-Za-z0-9_]*)\s*\Z")
_ITEM_WORDS = {"knowledge", "option", "input", "action", "output", "rule", "if"}


def _terminal_name(t: str) -> str:
    if t in _TERMINAL_NAMES:
        return _TERMINAL_NAMES[t]
    if t in _LOWER_KEYWORDS:
        return f"'{t.lower()}'"
    return t


def _expected(names: Sequence[str]) -> str:
    names = set(names)
    if "CONSEQUENTS" in names:  # a consequent can also start word by word (NAME)
        names.discard("NAME")
    if "CONDITION" in names or "CONJUNCTION" in names:
        names -= {"NAME", "CONJUNCTION"}
        names.add("CONDITION")
    if names & _ITEM_STARTS and not (names - _ITEM_STARTS - {"$END"}):
        return "a new item (knowledge, option, input, action, output, rule or IF)"
    if names >= _ITEM_STARTS:
        names = (names - _ITEM_STARTS) | {"__item__"}
    shown = sorted("a new item" if n == "__item__" else _terminal_name(n) for n in names)
    if len(shown) == 1:
        return shown[0]
    return ", ".join(shown[:-1]) + " or " + shown[-1]


def _describe_char(ch: str) -> str:
    if ch.isprintable() and not ch.isspace():
        return f"'{ch}'"
    return repr(ch)


_OPENERS = {"{": "}", "(": ")", "[": "]"}
_BRACKET_RE = re.compile(r"#[^\r\n]*|[{}()\[\]]")


def _unclosed_bracket(text: str) -> tuple[int, str] | None:
    """The offset and character of the innermost bracket never closed, if any."""
    stack: list[tuple[int, str]] = []
    for m in _BRACKET_RE.finditer(text):
        ch = m.group()
        if ch[0] == "#":
            continue
        if ch in _OPENERS:
            stack.append((m.start(), ch))
        elif stack and _OPENERS[stack[-1][1]] == ch:
            stack.pop()
    return stack[-1] if stack else None


def _syntax_diagnostic(error: Exception, text: str, index: LineIndex, filename: str) -> Diagnostic:
    from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedToken

    def at_end(expected: Sequence[str]) -> Diagnostic:
        span = index.end_span()
        notes: list[Note] = []
        help_text = None
        unclosed = _unclosed_bracket(text)
        if unclosed is not None:
            pos, ch = unclosed
            notes.append(Note(f"this '{ch}' is never closed", index.span(pos, pos + 1)))
            help_text = f"add the closing '{_OPENERS[ch]}'"
        message = "unexpected end of file"
        if expected:
            message += f"; expected {_expected(expected)}"
        return Diagnostic.make("KFR002", message, span, filename, help_text, notes)

    if isinstance(error, UnexpectedEOF):
        return at_end(sorted(error.expected))
    if isinstance(error, UnexpectedToken):
        tok = error.token
        expected = sorted(error.expected)
        if tok.type == "$END":
            return at_end(expected)
        span = _tok_span(tok)
        value = str(tok)
        # An item keyword (`action`, `rule` ...) inside a block, read as a name or hit
        # as a token: the block above lost its closing bracket.
        candidates = [(tok.start_pos, value.split(None, 1)[0] if value.split() else value)]
        window = max(0, tok.start_pos - 200)
        before = _LAST_WORD_RE.search(text, window, tok.start_pos)
        if before is not None:
            candidates.append((before.start(1), before.group(1)))
        for word_pos, word in candidates:
            if word.lower() not in _ITEM_WORDS:
                continue
            unclosed = _unclosed_bracket(text[:word_pos])
            if unclosed is None:
                continue
            pos, ch = unclosed
            opened = index.span(pos, pos + 1)
            at = index.span(word_pos, word_pos + len(word))
            return Diagnostic.make(
                "KFR002",
                f"'{ch}' opened on line {opened.line} is never closed before '{word}'",
                at,
                filename,
                f"add the closing '{_OPENERS[ch]}' before line {at.line}",
                [Note(f"this '{ch}' is never closed", opened)],
            )
        # a fast-path token holds several words: name the first one
        first = value.split(None, 1)[0] if value.split() else value
        shown = first if len(first) <= 40 else first[:37] + "..."
        message = f"unexpected '{shown}'; expected {_expected(expected)}"
        help_text = None
        before = _LAST_WORD_RE.search(text, max(0, tok.start_pos - 200), tok.start_pos)
        if before is not None and before.group(1).lower() in fastpath.RESERVED_WORDS:
            word = before.group(1)
            help_text = f"'{word}' is a keyword here; is something missing before it?"
        if tok.type in {"IF", "RULE"} and "THEN" in expected:
            help_text = "a rule needs THEN and at least one `ACTION IS TERM`"
        elif value.lower() in {"very", "somewhat", "not", "is", "and", "or"} and "NAME" in expected:
            help_text = f"'{value}' is a keyword and cannot be used as a name"
        return Diagnostic.make("KFR001", message, span, filename, help_text)
    if isinstance(error, UnexpectedCharacters):
        pos = error.pos_in_stream
        ch = text[pos] if 0 <= pos < len(text) else ""
        span = index.span(pos, pos + 1)
        allowed = sorted(error.allowed or ())
        message = f"unexpected character {_describe_char(ch)}"
        if allowed:
            message += f"; expected {_expected(allowed)}"
        return Diagnostic.make("KFR001", message, span, filename)
    return Diagnostic.make("KFR001", f"cannot parse: {error}", index.end_span(), filename)


def parse_syntax(
    text: str, filename: str = "<string>"
) -> tuple[KnowledgeFile | None, list[Diagnostic]]:
    """Parse `text` (BOM allowed) into a tree with spans and comments. Returns the tree,
    or None when there is a syntax error, and the syntax diagnostics."""

    text = strip_bom(text)
    index = LineIndex.of(text)
    # A big file makes hundreds of thousands of small objects, none of them cyclic;
    # the cyclic collector would only rescan them over and over.
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        tree, diagnostics = _parse_locked(text, index, filename)
        if tree is None:
            diagnostics = _more_syntax_errors(text, index, filename, diagnostics)
        return tree, diagnostics
    finally:
        if gc_was_enabled:
            gc.enable()


MAX_SYNTAX_ERRORS = 10
"""How many syntax errors one run reports (after the first, the parser resumes at the
next line that starts an item)."""

_SYNTAX_CODES = {"KFR001", "KFR002", "KFR004"}
_ITEM_LINE_RE = re.compile(
    r"^[ \t]*(?:knowledge|option|input|action|output|rule|if)(?![A-Za-z0-9_])",
    re.IGNORECASE | re.MULTILINE,
)


def _more_syntax_errors(
    text: str, index: LineIndex, filename: str, found: list[Diagnostic]
) -> list[Diagnostic]:
    """Resume after a syntax error at the next line that starts an item, with the text
    before it blanked out (so positions stay true), to report later syntax errors too.
    Only syntax is reported this way: names declared in the skipped part are unknown
    to the rest, so no semantic check runs on a file with syntax errors."""
    out = list(found)
    seen = {(d.code, d.span) for d in out}
    resume = 0
    for _ in range(MAX_SYNTAX_ERRORS - 1):
        errors = [d for d in out if d.code in _SYNTAX_CODES]
        if not errors:
            break
        last = errors[-1]
        if last.span.start >= len(text.rstrip()):
            break  # the end of the file: nothing after it to resume at
        # An item keyword that ended an unclosed block starts the next item itself;
        # otherwise resume on a later line.
        line = last.span.line
        start = index.starts[line - 1]
        if last.code != "KFR002" or start <= resume:
            start = index.starts[line] if line < len(index.starts) else len(text)
        m = _ITEM_LINE_RE.search(text, max(start, resume + 1))
        if m is None:
            break
        resume = m.start()
        blank = re.sub(r"[^\n]", " ", text[:resume])
        _, more = _parse_locked(blank + text[resume:], index, filename)
        new = [d for d in more if (d.code, d.span) not in seen]
        if not new:
            break
        seen.update((d.code, d.span) for d in new)
        out += new
    return out


def _parse_locked(
    text: str, index: LineIndex, filename: str
) -> tuple[KnowledgeFile | None, list[Diagnostic]]:
    from lark.exceptions import LarkError, VisitError

    with _lock:
        parser = _get_parser()
        _builder.begin(filename)
        try:
            tree: KnowledgeFile = parser.parse(text)
        except _TooDeep as deep:
            return None, [_too_deep(deep.span, filename)]
        except VisitError as wrapped:
            if isinstance(wrapped.orig_exc, _TooDeep):
                return None, [_too_deep(wrapped.orig_exc.span, filename)]
            raise wrapped.orig_exc from None
        except LarkError as error:
            return None, [*_builder.diagnostics, _syntax_diagnostic(error, text, index, filename)]
        except RecursionError:
            return None, [_too_deep(index.end_span(), filename)]
        finally:
            depth, keep = _builder.depth, _builder.keep
            _builder.depth, _builder.keep = {}, []
        diagnostics = _builder.diagnostics
        comments = [(t.start_pos, t.line, str(t).rstrip()) for t in _builder.comments]
        braces = _builder.braces
        _builder.comments, _builder.braces = [], {}
    del depth, keep
    if any(d.is_error for d in diagnostics):
        return None, diagnostics
    tree = _attach_comments(tree, comments, braces)
    tree = dataclasses.replace(tree, span=index.span(0, len(text)))
    return tree, diagnostics


def _too_deep(span: Span, filename: str) -> Diagnostic:
    return Diagnostic.make(
        "KFR004",
        f"condition nested more than {MAX_NESTING} levels deep",
        span,
        filename,
        "split the condition into several rules",
    )


# ---------------------------------------------------------------------------
# Comments → nodes

_Comment = tuple[int, int, str]  # (offset, line, text)


def _distribute(
    comments: list[_Comment], entries: Sequence[Any], open_line: int
) -> tuple[list[list[str]], list[str | None], str | None, list[str]]:
    """Share the comments of one block among its entries (in source order): a comment
    on the line where the previous entry ends is that entry's trailing comment (or the
    opening line's, before the first entry); other comments lead the next entry, or
    close the block after the last one."""
    leading: list[list[str]] = [[] for _ in entries]
    trailing: list[str | None] = [None] * len(entries)
    opening: str | None = None
    closing: list[str] = []
    ei = 0
    last = -1
    last_line = open_line
    for offset, line, text in comments:
        while ei < len(entries) and entries[ei].span.start < offset:
            last, last_line = ei, entries[ei].span.end_line
            ei += 1
        if line == last_line and last >= 0 and trailing[last] is None:
            trailing[last] = text
        elif line == last_line and last < 0 and opening is None:
            opening = text
        elif ei < len(entries):
            leading[ei].append(text)
        else:
            closing.append(text)
    return leading, trailing, opening, closing


def _attach_comments(
    tree: KnowledgeFile, comments: list[_Comment], braces: dict[int, tuple[int, int]]
) -> KnowledgeFile:
    items = list(tree.items)
    if not comments:
        return tree
    # Comments inside an item's span belong to that item; the rest sit between items.
    inside: list[list[_Comment]] = [[] for _ in items]
    between: list[_Comment] = []
    ii = 0
    for c in comments:
        while ii < len(items) and items[ii].span.end <= c[0]:
            ii += 1
        if ii < len(items) and items[ii].span.start <= c[0]:
            inside[ii].append(c)
        else:
            between.append(c)
    leading, trailing, _, closing = _distribute(between, items, -1)
    new_items: list[Item] = []
    for k, item in enumerate(items):
        new_items.append(_attach_item(item, leading[k], trailing[k], inside[k], braces))
    return dataclasses.replace(tree, items=tuple(new_items), trailing_comments=tuple(closing))


def _attach_item(
    item: Item,
    leading: list[str],
    trailing: str | None,
    inner: list[_Comment],
    braces: dict[int, tuple[int, int]],
) -> Item:
    if not leading and trailing is None and not inner:
        return item
    brace = braces.get(id(item))
    if brace is None:  # no block: comments inside a (multi-line) item lead it
        return dataclasses.replace(
            item, comments=tuple(leading + [t for _, _, t in inner]), trailing_comment=trailing
        )
    brace_line, brace_end = brace
    before = [t for off, _, t in inner if off < brace_end]
    body = [c for c in inner if c[0] >= brace_end]
    head = tuple(leading + before)
    if isinstance(item, Input):
        lead, trail, opening, closing = _distribute(body, item.sets, brace_line)
        sets = tuple(
            dataclasses.replace(s, comments=tuple(lead[i]), trailing_comment=trail[i])
            for i, s in enumerate(item.sets)
        )
        closing += [trailing] if trailing else []
        return dataclasses.replace(
            item, sets=sets, comments=head, trailing_comment=opening, end_comments=tuple(closing)
        )
    block = item.terms if isinstance(item, Action) else item
    assert isinstance(block, OutputBlock)
    block, opening = _attach_block(block, body, brace_line, trailing)
    if isinstance(item, Action):
        return dataclasses.replace(item, terms=block, comments=head, trailing_comment=opening)
    return dataclasses.replace(block, comments=head, trailing_comment=opening)


def _attach_block(
    block: OutputBlock, body: list[_Comment], brace_line: int, after_close: str | None
) -> tuple[OutputBlock, str | None]:
    entries: list[Any] = list(block.terms)
    if block.default is not None:
        entries.append(block.default)
        entries.sort(key=lambda e: e.span.start)
    lead, trail, opening, closing = _distribute(body, entries, brace_line)
    terms = []
    default_lead: tuple[str, ...] = ()
    default_trail = None
    for i, entry in enumerate(entries):
        if isinstance(entry, OutputTerm):
            terms.append(
                dataclasses.replace(entry, comments=tuple(lead[i]), trailing_comment=trail[i])
            )
        else:
            default_lead, default_trail = tuple(lead[i]), trail[i]
    closing += [after_close] if after_close else []
    return (
        dataclasses.replace(
            block,
            terms=tuple(terms),
            default_comments=default_lead,
            default_trailing_comment=default_trail,
            end_comments=tuple(closing),
        ),
        opening,
    )


def header_env_id(text: str) -> str | None:
    """The ENV of the file's `knowledge NAME for ENV` header, read by running the real
    parser only until the header has been seen (the header comes first in practice, so
    this costs next to nothing even on a 10,000-rule file). None when the file names no
    env, or when it cannot be parsed that far: the full check reports why."""
    from lark.exceptions import LarkError

    text = strip_bom(text)
    with _lock:
        parser = _get_parser()
        _builder.begin("<header>")
        try:
            expected = ("KNOWLEDGE", "NAME", "FOR", "ENV_ID")
            seen = 0  # how much of `expected` the last tokens matched
            for token in parser.parse_interactive(text).iter_parse():
                if token.type == expected[seen]:
                    seen += 1
                    if seen == len(expected):
                        return str(token)
                elif seen == 2:
                    return None  # `knowledge NAME` without `for`: no env
                else:
                    seen = 1 if token.type == "KNOWLEDGE" else 0
            return None
        except (LarkError, _TooDeep, RecursionError):
            return None
        finally:
            # leave the shared builder as a full parse expects to find it
            _builder.depth, _builder.keep = {}, []
            _builder.comments, _builder.braces = [], {}
