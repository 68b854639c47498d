"""The lexer of grammar/kfr.lark: Lark's contextual lexing, with less work per token.

Lark's contextual lexer reads each token with only the terminals the LALR parser can
take in its current state (so `min` is a keyword after `=` but a name after `IS`).
`KfrLexer` does exactly that, from the same two sources — the grammar's terminals
(Lark's `LexerConf`) and the parser's own table, read at the first parse — but with one
compiled alternation per distinct set of acceptable terminals, tried in Lark's order
and with Lark's keyword rule, in a loop that makes each `Token` directly. No terminal
is written down here: a change to the grammar changes what this lexer reads.

Where nothing the state accepts matches, the rest of the text is handed to Lark's own
`ContextualLexer`, so every lexing error (and the token it names) is Lark's.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Collection, Iterator
from typing import Any

from lark.lexer import ContextualLexer, Lexer, LexerState, TerminalDef, Token

_Match = Callable[[str, int, int], "re.Match[str] | None"]

_new_str = str.__new__

_MEMO_LIMIT = 4096
"""How many words each keyword table remembers (it also remembers the names it was
asked about, so it is capped for a long-lived language server)."""


def _has_newline(regexp: str) -> bool:
    """Whether a terminal may span lines (the test Lark's own lexer uses)."""
    return (
        "\n" in regexp
        or "\\n" in regexp
        or "\\s" in regexp
        or "[^" in regexp
        or ("(?s" in regexp and "." in regexp)
    )


class _Keywords:
    """Lark's keyword rule for one regexp terminal (NAME): a word it matched whose whole
    text is one of the string terminals of the same state ("if"i ...) is that
    terminal. The answers are remembered per word, up to _MEMO_LIMIT words."""

    __slots__ = ("fullmatch", "memo")

    def __init__(self, strings: list[TerminalDef], flags: int) -> None:
        pattern = "|".join(f"(?P<{t.name}>{t.pattern.to_regexp()})" for t in strings)
        self.fullmatch = re.compile(pattern, flags).fullmatch
        self.memo: dict[str, str | None] = {}

    def type_of(self, word: str) -> str | None:
        m = self.fullmatch(word)
        found = m.lastgroup if m is not None else None
        if len(self.memo) < _MEMO_LIMIT:
            self.memo[word] = found
        return found


class _Scanner:
    """The terminals one parser state accepts (and the ignored ones), as Lark's
    `BasicLexer` would try them: sorted by priority, longest possible match, pattern
    length and name; a string terminal that a regexp terminal also matches (and with
    flags it allows) is found through that terminal's `_Keywords`."""

    __slots__ = ("match", "how")

    def __init__(self, terminals: list[TerminalDef], ignore: frozenset[str], flags: int) -> None:
        terminals = sorted(
            terminals,
            key=lambda t: (-t.priority, -t.pattern.max_width, -len(t.pattern.value), t.name),
        )
        embedded: set[str] = set()
        keywords: dict[str, _Keywords] = {}
        strings = [t for t in terminals if t.pattern.type == "str"]
        for regexp in (t for t in terminals if t.pattern.type == "re"):
            compiled = re.compile(regexp.pattern.to_regexp(), flags)
            unless = []
            for s in strings:
                if s.priority != regexp.priority:
                    continue
                m = compiled.match(s.pattern.value)
                if m is not None and m.group(0) == s.pattern.value:
                    unless.append(s)
                    if s.pattern.flags <= regexp.pattern.flags:
                        embedded.add(s.name)
            if unless:
                keywords[regexp.name] = _Keywords(unless, flags)
        kept = [t for t in terminals if t.name not in embedded]
        pattern = "|".join(f"(?P<{t.name}>{t.pattern.to_regexp()})" for t in kept)
        self.match: _Match = re.compile(pattern, flags).match
        # What else a match of each terminal needs: nothing (None, most tokens), or the
        # lines it may span counted, being skipped, the keyword rule (see `_How`).
        self.how: dict[str, _How | None] = {}
        for t in kept:
            lines = _has_newline(t.pattern.to_regexp())
            ignored = t.name in ignore
            kw = keywords.get(t.name)
            plain = not (lines or ignored or kw)
            self.how[t.name] = None if plain else _How(lines, ignored, kw)


class _How:
    """How a match of one terminal is taken, when it is not simply a token."""

    __slots__ = ("lines", "ignore", "keywords")

    def __init__(self, lines: bool, ignore: bool, keywords: _Keywords | None) -> None:
        self.lines = lines  # it may hold line breaks: count them
        self.ignore = ignore  # white space, comments: no token
        self.keywords = keywords


class KfrLexer(Lexer):
    """Contextual lexing over the terminals in `lexer_conf` (see the module doc)."""

    __future_interface__ = 2  # lex(lexer_state, parser_state), as Lark's own lexers

    def __init__(self, lexer_conf: Any) -> None:
        if lexer_conf.callbacks or lexer_conf.postlex or lexer_conf.use_bytes:
            raise ValueError("KfrLexer takes no lexer callbacks, postlex or bytes input")
        self.conf = lexer_conf
        self.by_name: dict[str, TerminalDef] = dict(lexer_conf.terminals_by_name)
        self.ignore = frozenset(lexer_conf.ignore)
        self.flags: int = lexer_conf.g_regex_flags
        self.table: Any = None  # the parse table the scanners below were made for
        self.scanners: dict[int, _Scanner] = {}
        self.by_accepts: dict[frozenset[str], _Scanner] = {}
        self.lark_lexer: ContextualLexer | None = None

    def _scanner(self, state: int) -> _Scanner:
        """The scanner of a parser state, made on its first use (most of the table's
        states are never reached by most files)."""
        accepts = frozenset(self.table.states[state]) | self.ignore
        scanner = self.by_accepts.get(accepts)
        if scanner is None:
            terminals = [self.by_name[n] for n in accepts if n in self.by_name]
            scanner = self.by_accepts[accepts] = _Scanner(terminals, self.ignore, self.flags)
        self.scanners[state] = scanner
        return scanner

    def _lark(self) -> ContextualLexer:
        """Lark's contextual lexer over the same terminals and table, for the errors."""
        if self.lark_lexer is None:
            states: dict[int, Collection[str]] = {
                s: list(row) for s, row in self.table.states.items()
            }
            self.lark_lexer = ContextualLexer(self.conf, states)
        return self.lark_lexer

    def lex(self, lexer_state: LexerState, parser_state: Any) -> Iterator[Token]:
        table = parser_state.parse_conf.parse_table
        if table is not self.table:
            self.table, self.scanners, self.by_accepts, self.lark_lexer = table, {}, {}, None
        scanners = self.scanners
        stack = parser_state.state_stack  # the parser pushes and pops it in place
        counter = lexer_state.line_ctr
        text = lexer_state.text.text
        end = lexer_state.text.end
        pos = counter.char_pos
        line = counter.line
        line_start = counter.line_start_pos
        while pos < end:
            scanner = scanners.get(stack[-1]) or self._scanner(stack[-1])
            m = scanner.match(text, pos, end)
            if m is None:
                # Nothing this state accepts: Lark's lexer says why, from here.
                counter.char_pos, counter.line = pos, line
                counter.line_start_pos, counter.column = line_start, pos - line_start + 1
                yield from self._lark().lex(lexer_state, parser_state)
                return
            kind: str = m.lastgroup  # type: ignore[assignment]
            start = pos
            pos = m.end()
            column = start - line_start + 1
            token_line = line
            how = scanner.how[kind]
            if how is not None:
                if how.lines:
                    breaks = text.count("\n", start, pos)
                    if breaks:
                        line += breaks
                        line_start = text.rindex("\n", start, pos) + 1
                if how.ignore:
                    continue
                value = m.group()
                keywords = how.keywords
                if keywords is not None:
                    memo = keywords.memo
                    found = memo[value] if value in memo else keywords.type_of(value)
                    if found is not None:
                        kind = found
            else:
                value = m.group()
            tok = _new_str(Token, value)
            tok.type = kind
            tok.value = value
            tok.start_pos = start
            tok.line = token_line
            tok.column = column
            tok.end_line = line
            tok.end_column = pos - line_start + 1
            tok.end_pos = pos
            counter.char_pos, counter.line = pos, line
            counter.line_start_pos, counter.column = line_start, pos - line_start + 1
            lexer_state.last_token = tok
            yield tok
