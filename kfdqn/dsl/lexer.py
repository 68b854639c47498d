"""The lexer of grammar/kfr.lark: Lark's contextual lexing, with less work per token.

Lark's contextual lexer reads each token with only the terminals the LALR parser can
take in its current state (so `min` is a keyword after `=` but a name after `IS`).
`KfrLexer` does exactly that, from the same two sources — the grammar's terminals
(Lark's `LexerConf`) and the parser's own table, read at the first parse — but with one
compiled alternation per distinct set of acceptable terminals, tried in Lark's order
and with Lark's keyword rule, in a loop that makes each `Token` directly. The ignored
terminals (white space, comments) are skipped by the same match as the token after
them, where that cannot change what is read: when no other terminal of the state can
begin with a character an ignored one begins with (`_skip_head`; otherwise they are
matched one by one, as Lark does). No terminal is written down here: a change to the
grammar changes what this lexer reads.

Where nothing the state accepts matches, the rest of the text is handed to Lark's own
`ContextualLexer`, so every lexing error (and the token it names) is Lark's.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Collection, Iterator
from functools import cache
from re import _constants as sre_constants  # the parsed form of a regexp, as Lark reads it
from re import _parser as sre_parse
from typing import Any

from lark.lexer import ContextualLexer, Lexer, LexerState, TerminalDef, Token

_Match = Callable[[str, int, int], "re.Match[str] | None"]

_new_str = str.__new__

_UNSEEN = object()  # a word a keyword table has not been asked about yet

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


_Items = Any  # a parsed regexp: a sequence of (opcode, argument) pairs


@cache
def _parsed(regexp: str, flags: int) -> _Items:
    """The parsed form of a terminal's regexp (each is read for many parser states)."""
    return sre_parse.parse(regexp, flags)


def _same(a: str, ch: str, flags: int) -> bool:
    if flags & re.IGNORECASE:
        return a.lower() == ch.lower() or a.upper() == ch.upper()
    return a == ch


_CATEGORIES = {
    sre_constants.CATEGORY_DIGIT: r"\d", sre_constants.CATEGORY_NOT_DIGIT: r"\D",
    sre_constants.CATEGORY_SPACE: r"\s", sre_constants.CATEGORY_NOT_SPACE: r"\S",
    sre_constants.CATEGORY_WORD: r"\w", sre_constants.CATEGORY_NOT_WORD: r"\W",
}  # fmt: skip


def _in_set(items: _Items, ch: str, flags: int) -> bool | None:
    """Whether `ch` is in a character class (None: cannot tell)."""
    negate = False
    found = False
    for op, av in items:
        if op is sre_constants.NEGATE:
            negate = True
        elif op is sre_constants.LITERAL:
            found = found or _same(chr(av), ch, flags)
        elif op is sre_constants.RANGE:
            lo, hi = av
            cases = {ch, ch.lower(), ch.upper()} if flags & re.IGNORECASE else {ch}
            found = found or any(lo <= ord(c) <= hi for c in cases)
        elif op is sre_constants.CATEGORY and av in _CATEGORIES:
            found = found or re.match(_CATEGORIES[av], ch, flags) is not None
        else:
            return None
    return found != negate


def _may_start(items: _Items, ch: str, flags: int) -> tuple[bool, bool]:
    """(whether a match of `items` may begin with `ch`, whether it may be empty), read
    from the parsed regexp; "it may" wherever that cannot be told for sure."""
    for op, av in items:
        if op is sre_constants.LITERAL:
            may, empty = _same(chr(av), ch, flags), False
        elif op is sre_constants.IN:
            inside = _in_set(av, ch, flags)
            may, empty = inside is not False, False
        elif op is sre_constants.SUBPATTERN:
            _, add, remove, sub = av
            may, empty = _may_start(sub, ch, (flags | add) & ~remove)
        elif op is sre_constants.BRANCH:
            ways = [_may_start(b, ch, flags) for b in av[1]]
            may, empty = any(w[0] for w in ways), any(w[1] for w in ways)
        elif op in (sre_constants.MAX_REPEAT, sre_constants.MIN_REPEAT,
                    sre_constants.POSSESSIVE_REPEAT):  # fmt: skip
            lo, _, sub = av
            may, empty = _may_start(sub, ch, flags)
            empty = empty or lo == 0
        elif op is sre_constants.ATOMIC_GROUP:
            may, empty = _may_start(av, ch, flags)
        elif op is sre_constants.AT:  # ^, $, \b ...: nothing consumed
            may, empty = False, True
        else:  # any character, a lookaround, a back reference ...: assume it may
            return True, False
        if may:
            return True, False
        if not empty:
            return False, False
    return False, True


@cache
def _may_begin_with(regexp: str, flags: int, chars: frozenset[str]) -> bool:
    """Whether a match of `regexp` may begin with one of `chars` (asked once per
    terminal, not once per parser state)."""
    items = _parsed(regexp, flags)
    return any(_may_start(items, ch, flags)[0] for ch in chars)


def _first_chars(items: _Items, flags: int) -> set[str] | None:
    """The characters a match of `items` can begin with, when they are a short list
    (literals and small classes of literals or ranges); None otherwise."""
    if not items:
        return None
    op, av = items[0]
    if op is sre_constants.LITERAL:
        chars = {chr(av)}
    elif op is sre_constants.IN:
        chars = set()
        for iop, iav in av:
            if iop is sre_constants.LITERAL:
                chars.add(chr(iav))
            elif iop is sre_constants.RANGE and iav[1] - iav[0] < 256:
                chars.update(chr(c) for c in range(iav[0], iav[1] + 1))
            else:
                return None
    elif op is sre_constants.SUBPATTERN:
        _, add, remove, sub = av
        return _first_chars(sub, (flags | add) & ~remove)
    elif op is sre_constants.BRANCH:
        ways = [_first_chars(b, flags) for b in av[1]]
        return None if any(w is None for w in ways) else set().union(*ways)  # type: ignore[arg-type]
    elif op in (sre_constants.MAX_REPEAT, sre_constants.POSSESSIVE_REPEAT) and av[0] >= 1:
        return _first_chars(av[2], flags)
    else:
        return None
    if flags & re.IGNORECASE:
        chars |= {c.lower() for c in chars} | {c.upper() for c in chars}
    return chars


def _skip_head(ignored: list[TerminalDef], others: list[TerminalDef], flags: int) -> str | None:
    """A regexp that skips a run of the ignored terminals, to put before the others, or
    None when that could read a text otherwise than Lark does. Lark takes, at each
    position, the first terminal (in its order) that matches; an ignored one is taken
    wherever it matches if no other terminal can begin with a character it begins with.
    The run is matched atomically, so a failed token is never looked for inside it."""
    if not ignored:
        return None
    starts: set[str] = set()
    for t in ignored:
        chars = _first_chars(_parsed(t.pattern.to_regexp(), flags), flags)
        if chars is None:
            return None
        starts |= chars
    begins = frozenset(starts)
    if any(_may_begin_with(t.pattern.to_regexp(), flags, begins) for t in others):
        return None
    return "(?>(?:" + "|".join(t.pattern.to_regexp() for t in ignored) + ")*)"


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
    flags it allows) is found through that terminal's `_Keywords`. With a `skip` (see
    `_skip_head`), `match` also steps over the ignored text before the token, and
    `skip` alone steps over ignored text that no token follows."""

    __slots__ = ("match", "terminal", "skip")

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
        head = _skip_head([t for t in kept if t.name in ignore],
                          [t for t in terminals if t.name not in ignore], flags)  # fmt: skip
        self.skip: _Match | None = None
        if head is not None:
            self.skip = re.compile(head, flags).match
            kept = [t for t in kept if t.name not in ignore]
        pattern = "|".join(f"(?P<{t.name}>{t.pattern.to_regexp()})" for t in kept)
        if head is not None:
            pattern = f"{head}(?:{pattern})"
        compiled = re.compile(pattern, flags)
        self.match: _Match = compiled.match
        # By the number of its group in the pattern (a match's `lastindex`), each
        # terminal's name and what else a match of it needs: nothing (None, most
        # tokens), or the lines it may span counted, being skipped, the keyword rule
        # (see `_How`).
        self.terminal: list[tuple[str, _How | None] | None] = [None] * (compiled.groups + 1)
        for t in kept:
            lines = _has_newline(t.pattern.to_regexp())
            ignored = t.name in ignore
            kw = keywords.get(t.name)
            plain = not (lines or ignored or kw)
            how = None if plain else _How(lines, ignored, kw)
            self.terminal[compiled.groupindex[t.name]] = (t.name, how)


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
        # The first line break not yet counted: a token that starts before it (or on it)
        # is on `line`, so lines are counted once per line, not once per token.
        nl = text.find("\n", pos, end)
        if nl < 0:
            nl = end
        tok = None
        stuck = False  # nothing this state accepts matches at `pos`
        # Lark's line counter and last token are written back when this loop stops (at
        # the end, when the parser stops asking, or before Lark's lexer takes over): no
        # one reads them in between.
        try:
            while pos < end:
                scanner = scanners.get(stack[-1]) or self._scanner(stack[-1])
                m = scanner.match(text, pos, end)
                if m is None:
                    if scanner.skip is not None:  # ignored text, then no token (or the end)
                        pos = scanner.skip(text, pos, end).end()  # type: ignore[union-attr]
                        if pos > nl:
                            line += text.count("\n", nl, pos)
                            line_start = text.rindex("\n", nl, pos) + 1
                            nl = text.find("\n", pos, end)
                            if nl < 0:
                                nl = end
                        if pos >= end:
                            break
                    stuck = True
                    break
                group: int = m.lastindex  # type: ignore[assignment]
                kind, how = scanner.terminal[group]  # type: ignore[misc]
                value: str = m.group(group)
                pos = m.end()
                start = pos - len(value)  # after the ignored text the match stepped over
                if start > nl:  # which held line breaks
                    line += text.count("\n", nl, start)
                    line_start = text.rindex("\n", nl, start) + 1
                    nl = text.find("\n", start, end)
                    if nl < 0:
                        nl = end
                column = start - line_start + 1
                token_line = line
                if how is not None:
                    if how.lines and pos > nl:
                        line += text.count("\n", nl, pos)
                        line_start = text.rindex("\n", nl, pos) + 1
                        nl = text.find("\n", pos, end)
                        if nl < 0:
                            nl = end
                    if how.ignore:
                        continue
                    keywords = how.keywords
                    if keywords is not None:
                        found = keywords.memo.get(value, _UNSEEN)
                        if found is _UNSEEN:
                            found = keywords.type_of(value)
                        if found is not None:
                            kind = found
                tok = _new_str(Token, value)
                tok.type = kind
                tok.value = value
                tok.start_pos = start
                tok.line = token_line
                tok.column = column
                tok.end_line = line
                tok.end_column = pos - line_start + 1
                tok.end_pos = pos
                yield tok
        finally:
            counter.char_pos, counter.line = pos, line
            counter.line_start_pos, counter.column = line_start, pos - line_start + 1
            if tok is not None:
                lexer_state.last_token = tok
        if stuck:  # Lark's lexer says why, from here
            yield from self._lark().lex(lexer_state, parser_state)
