"""Syntax errors → diagnostics, and recovery: reporting the later syntax errors too.

`syntax_diagnostic` turns one Lark error into a KFR001/KFR002 diagnostic in the words
of the language ("expected a condition (INPUT IS SET)", "'{' opened on line 3 is never
closed before 'action'"). `more_syntax_errors` resumes after an error at the next line
that starts an item, with the text before it blanked out (so positions stay true), up
to MAX_SYNTAX_ERRORS in all.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from typing import Any

from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedToken

from kfdqn.dsl.builder import tok_span
from kfdqn.dsl.codes import declare
from kfdqn.dsl.diagnostics import Diagnostic, Note
from kfdqn.dsl.grammar import RESERVED
from kfdqn.dsl.source import LineIndex

KFR001 = declare("KFR001", "error", "syntax error: unexpected token or character")
KFR002 = declare("KFR002", "error", "unterminated construct (a block or bracket never closed)")

MAX_SYNTAX_ERRORS = 10
"""How many syntax errors one run reports (after the first, the parser resumes at the
next line that starts an item)."""

SYNTAX_CODES = frozenset({"KFR001", "KFR002", "KFR004"})

# Friendly names of terminals in "expected …" messages. CONDITION and CONSEQUENTS stand
# for a NAME that starts a condition or the consequents (see `_expected_in`).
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
    "CONSEQUENTS": "a consequent (ACTION IS TERM)",
}
_LOWER_KEYWORDS = {
    "KNOWLEDGE", "FOR", "OPTION", "INPUT", "IN", "OBS", "MIN", "MAX", "MEAN", "ABS",
    "LEARNED", "ACTION", "OUTPUT", "DEFAULT", "RULE", "VERY", "SOMEWHAT",
}  # fmt: skip
_ITEM_STARTS = {"KNOWLEDGE", "OPTION", "INPUT", "ACTION", "OUTPUT", "RULE", "IF"}
_LAST_WORD_RE = re.compile(r"(?<![A-Za-z0-9_])([A-Za-z_][A-Za-z0-9_]*)\s*\Z")
_ITEM_WORDS = {"knowledge", "option", "input", "action", "output", "rule", "if"}


def _terminal_name(t: str) -> str:
    if t in _TERMINAL_NAMES:
        return _TERMINAL_NAMES[t]
    if t in _LOWER_KEYWORDS:
        return f"'{t.lower()}'"
    return t


def _expected_in(error: Exception, names: Sequence[str]) -> set[str]:
    """The terminals the parser could take, with a NAME that starts a condition or the
    consequents (right after THEN) called so (the parser state's productions tell)."""
    out = set(names)
    state = getattr(error, "state", None)
    if state is None or "NAME" not in out:
        return out
    goes_on = state.parse_conf.states[state.position]
    if "not_expr" in goes_on:  # a condition (`NAME IS ...`, NOT, a parenthesis) may start
        out.discard("NAME")
        out.add("CONDITION")
    elif "consequent" in goes_on and _after(state, "THEN"):
        out.discard("NAME")
        out.add("CONSEQUENTS")
    return out


def _after(state: Any, terminal: str) -> bool:
    """Whether the last thing the parser took is a `terminal` token."""
    values = state.value_stack
    return bool(values) and getattr(values[-1], "type", None) == terminal


def _expected(names: set[str]) -> str:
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


def syntax_diagnostic(error: Exception, text: str, index: LineIndex, filename: str) -> Diagnostic:
    """The diagnostic of one Lark error raised while parsing `text`."""

    def at_end(expected: set[str]) -> Diagnostic:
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
        return Diagnostic.make(KFR002, message, span, filename, help_text, notes)

    if isinstance(error, UnexpectedEOF):
        return at_end(_expected_in(error, error.expected))
    if isinstance(error, UnexpectedToken):
        tok = error.token
        expected = _expected_in(error, error.expected)
        if tok.type == "$END":
            return at_end(expected)
        span = tok_span(tok)
        value = str(tok)
        # An item keyword (`action`, `rule` ...) inside a block, read as a name or hit
        # as a token: the block above lost its closing bracket.
        candidates = [(tok.start_pos, value)]
        before = _LAST_WORD_RE.search(text, max(0, tok.start_pos - 200), tok.start_pos)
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
                KFR002,
                f"'{ch}' opened on line {opened.line} is never closed before '{word}'",
                at,
                filename,
                f"add the closing '{_OPENERS[ch]}' before line {at.line}",
                [Note(f"this '{ch}' is never closed", opened)],
            )
        shown = value if len(value) <= 40 else value[:37] + "..."
        message = f"unexpected '{shown}'; expected {_expected(expected)}"
        help_text = None
        if before is not None and before.group(1).lower() in RESERVED:
            word = before.group(1)
            help_text = f"'{word}' is a keyword here; is something missing before it?"
        if tok.type in {"IF", "RULE"} and "THEN" in expected:
            help_text = "a rule needs THEN and at least one `ACTION IS TERM`"
        elif value.lower() in {"very", "somewhat", "not", "is", "and", "or"} and (
            expected & {"NAME", "CONDITION", "CONSEQUENTS"}
        ):
            help_text = f"'{value}' is a keyword and cannot be used as a name"
        return Diagnostic.make(KFR001, message, span, filename, help_text)
    if isinstance(error, UnexpectedCharacters):
        pos = error.pos_in_stream
        ch = text[pos] if 0 <= pos < len(text) else ""
        span = index.span(pos, pos + 1)
        allowed = _expected_in(error, sorted(error.allowed or ()))
        message = f"unexpected character {_describe_char(ch)}"
        if allowed:
            message += f"; expected {_expected(allowed)}"
        return Diagnostic.make(KFR001, message, span, filename)
    return Diagnostic.make(KFR001, f"cannot parse: {error}", index.end_span(), filename)


_ITEM_LINE_RE = re.compile(
    r"^[ \t]*(?:knowledge|option|input|action|output|rule|if)(?![A-Za-z0-9_])",
    re.IGNORECASE | re.MULTILINE,
)

ParseOnce = Callable[[str], list[Diagnostic]]
"""Parses a text (with the same line index and filename) and returns its diagnostics."""


def more_syntax_errors(
    text: str, index: LineIndex, found: list[Diagnostic], parse_once: ParseOnce
) -> list[Diagnostic]:
    """`found` and the syntax errors after them: resume at the next line that starts an
    item, with the text before it blanked out. Only syntax is reported this way: names
    declared in the skipped part are unknown to the rest, so no semantic check runs on
    a file with syntax errors."""
    out = list(found)
    seen = {(d.code, d.span) for d in out}
    resume = 0
    for _ in range(MAX_SYNTAX_ERRORS - 1):
        errors = [d for d in out if d.code in SYNTAX_CODES]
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
        new = [d for d in parse_once(blank + text[resume:]) if (d.code, d.span) not in seen]
        if not new:
            break
        seen.update((d.code, d.span) for d in new)
        out += new
    return out
