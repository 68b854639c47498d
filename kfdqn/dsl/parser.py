"""Text → AST, the one way: Lark's LALR parser over grammar/kfr.lark, its tokens read by
`lexer.KfrLexer` (Lark's contextual lexing, from the same terminals), with the
transformer of `builder.py` called as it reduces (no parse tree is built).

The parser is built once per process (its analysed grammar cached per user between
runs); it keeps no state between parses: what one parse collects lives in a
`builder.ParseState` set for that parse alone. Syntax errors become diagnostics
(`recovery.py`), comments are attached to the nodes afterwards (`comments.py`).

Library code: nothing here prints, exits or raises for bad input; `parse_syntax`
returns the tree (or None) and the diagnostics.
"""

from __future__ import annotations

import dataclasses
import gc
import hashlib
import os
from functools import lru_cache

import lark
from lark.exceptions import LarkError, VisitError

from kfdqn.dsl import builder
from kfdqn.dsl.ast import KnowledgeFile, Span
from kfdqn.dsl.builder import KFR004, MAX_NESTING, Builder, ParseState, TooDeep
from kfdqn.dsl.comments import attach_comments
from kfdqn.dsl.diagnostics import Diagnostic
from kfdqn.dsl.grammar import grammar_text
from kfdqn.dsl.lexer import KfrLexer
from kfdqn.dsl.recovery import more_syntax_errors, syntax_diagnostic
from kfdqn.dsl.source import LineIndex, strip_bom


def _cache_file() -> str | None:
    """Where Lark may keep its analysed grammar between runs: a per-user cache folder,
    keyed by the grammar's hash, the lexer and Lark's version (so checkouts with another
    lexer keep their own file). None when there is no writable place (then the grammar
    is analysed every time)."""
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
    return os.path.join(folder, f"kfr-{digest}-{KfrLexer.__name__}-lark{lark.__version__}.cache")


@lru_cache(maxsize=1)
def _parser() -> lark.Lark:
    options = dict(
        parser="lalr",
        lexer=KfrLexer,
        transformer=Builder(),
        maybe_placeholders=False,
    )
    cache = _cache_file()
    try:
        parser = lark.Lark(grammar_text(), cache=cache or False, **options)
    except Exception:  # a stale or broken cache file: analyse the grammar afresh
        parser = lark.Lark(grammar_text(), **options)
    # What exists now (the modules loaded so far and this parser's tables) lives as long
    # as the process; frozen, it is left out of the full collections that a large
    # file's tree sets off, each of which would otherwise walk all of it again (on the
    # 10,000-rule lint: one full collection fewer, and each smaller by ~36k objects).
    gc.freeze()
    return parser


def _too_deep(span: Span, filename: str) -> Diagnostic:
    return Diagnostic.make(
        KFR004,
        f"condition nested more than {MAX_NESTING} levels deep",
        span,
        filename,
        "split the condition into several rules",
    )


def _parse_once(
    text: str, index: LineIndex, filename: str
) -> tuple[KnowledgeFile | None, list[Diagnostic]]:
    """One run of the parser: the bare tree (no comments yet) or None, and the
    diagnostics."""
    state = ParseState(filename)
    token = builder.current.set(state)
    try:
        tree: KnowledgeFile = _parser().parse(text)
    except TooDeep as deep:
        return None, [_too_deep(deep.span, filename)]
    except VisitError as wrapped:
        if isinstance(wrapped.orig_exc, TooDeep):
            return None, [_too_deep(wrapped.orig_exc.span, filename)]
        raise wrapped.orig_exc from None
    except LarkError as error:
        return None, [*state.diagnostics, syntax_diagnostic(error, text, index, filename)]
    except RecursionError:
        return None, [_too_deep(index.end_span(), filename)]
    finally:
        builder.current.reset(token)
    if any(d.is_error for d in state.diagnostics):
        return None, state.diagnostics
    return tree, state.diagnostics


def parse_syntax(
    text: str, filename: str = "<string>"
) -> tuple[KnowledgeFile | None, list[Diagnostic]]:
    """Parse `text` (BOM allowed) into a tree with spans and comments. Returns the tree,
    or None when there is a syntax error, and the syntax diagnostics."""
    text = strip_bom(text)
    index = LineIndex.of(text)
    tree, diagnostics = _parse_once(text, index, filename)
    if tree is None:
        diagnostics = more_syntax_errors(
            text, index, diagnostics, lambda again: _parse_once(again, index, filename)[1]
        )
        return None, diagnostics
    tree = attach_comments(tree, text)
    return dataclasses.replace(tree, span=index.span(0, len(text))), diagnostics


def header_env_id(text: str) -> str | None:
    """The ENV of the file's `knowledge NAME for ENV` header, read by running the real
    parser only until the header has been seen (the header comes first in practice, so
    this costs next to nothing even on a 10,000-rule file). None when the file names no
    env, or when it cannot be parsed that far: the full check reports why."""
    text = strip_bom(text)
    token = builder.current.set(ParseState("<header>"))
    try:
        expected = ("KNOWLEDGE", "NAME", "FOR", "ENV_ID")
        seen = 0  # how much of `expected` the last tokens matched
        for tok in _parser().parse_interactive(text).iter_parse():
            if tok.type == expected[seen]:
                seen += 1
                if seen == len(expected):
                    return str(tok)
            elif seen == 2:
                return None  # `knowledge NAME` without `for`: no env
            else:
                seen = 1 if tok.type == "KNOWLEDGE" else 0
        return None
    except (LarkError, TooDeep, RecursionError):
        return None
    finally:
        builder.current.reset(token)
