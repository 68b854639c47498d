"""kfdqn.dsl.lexer: the parser's lexer reads every text as Lark's contextual lexer does.

The diagnostics, the spans the exporter patches and the LSP's positions all come from
the tokens, so the two are compared token for token (type, text, line, column, offsets)
on every shipped file, and error for error (kind, position, offending token, expected
terminals) on broken variants of them.
"""

from __future__ import annotations

import random
from pathlib import Path

import lark
import pytest
from lark.exceptions import UnexpectedInput

from kfdqn.dsl.grammar import grammar_text
from kfdqn.dsl.lexer import KfrLexer
from kfdqn.dsl.parser import parse_syntax

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted([*ROOT.glob("rules/*.kfr"), *ROOT.glob("examples/**/*.kfr")])


@pytest.fixture(scope="module")
def parsers() -> tuple[lark.Lark, lark.Lark]:
    def build(lexer: object) -> lark.Lark:
        return lark.Lark(grammar_text(), parser="lalr", lexer=lexer, maybe_placeholders=False)

    return build("contextual"), build(KfrLexer)


def outcome(parser: lark.Lark, text: str) -> tuple:
    """The tokens of the parse tree with their positions, or what the error says."""
    try:
        tree = parser.parse(text)
    except UnexpectedInput as error:
        tok = getattr(error, "token", None)
        expected = getattr(error, "expected", None) or getattr(error, "allowed", None)
        state = error.state  # state numbers differ between two Lark instances
        accepts = sorted(state.parse_conf.states[state.position]) if state else None
        return (
            type(error).__name__,
            error.pos_in_stream,
            error.line,
            error.column,
            None if tok is None else (tok.type, str(tok), tok.start_pos, tok.end_pos),
            sorted(expected or ()),
            accepts,
        )
    return tuple(
        (t.type, str(t), t.start_pos, t.end_pos, t.line, t.column, t.end_line, t.end_column)
        for t in tree.scan_values(lambda v: isinstance(v, lark.Token))
    )


def test_there_are_shipped_files():
    assert len(SHIPPED) >= 4


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(ROOT)))
def test_shipped_files_lex_as_lark_lexes_them(parsers, path: Path):
    text = path.read_text(encoding="utf-8").lstrip("\ufeff")
    ref, ours = parsers
    got = outcome(ours, text)
    assert got == outcome(ref, text)
    assert isinstance(got[0], tuple)  # a shipped file parses


CONTEXT = [
    # a keyword where a name could stand is the keyword; where none could, a name
    "knowledge k\ninput min = obs[0] in [0, 1] { max = gaussian(0, 1) }\n",
    "knowledge k for CartPole-v0\naction default = 0\n",
    # a keyword as the start of a longer word where only keywords may follow
    "knowledge k\nIF a IS b THENc IS d\n",
    "IF a IS b\r\nTHEN c IS d # done\n\n# end",
    # line breaks are counted once per line: blank lines, comments and breaks between
    # the words of one item, and after the last one
    "\n\nknowledge k\n\n\n  # a\n\n\tIF a IS b # c\n\n\n  THEN\n\n c\nIS\r\n\r\nd\n\n",
    "# only\n#comments\n\n",
    # errors: a character no terminal takes, one no terminal of the state takes
    "knowledge k\nIF a IS b THEN c IS d ; e\n",
    "knowledge k\nIF a IS é THEN c IS d\n",
    "knowledge k\ninput x = obs[0] in [0, 1] { s = gaussian(0, 1) @ }\n",
    "knowledge k for\n",
    "knowledge k\ninput x = obs[1.2.3] in [0, 1e] {\n",
]


@pytest.mark.parametrize("text", CONTEXT)
def test_contextual_cases_and_errors(parsers, text: str):
    ref, ours = parsers
    assert outcome(ours, text) == outcome(ref, text)


def test_broken_variants_fail_as_lark_fails(parsers):
    ref, ours = parsers
    texts = [p.read_text(encoding="utf-8").lstrip("\ufeff") for p in SHIPPED]
    pieces = ["if", "THEN", "is", "not", "(", ")", "{", "}", "]", "=", ":", "@", "1.2.3",
              "-", "min", "for", "x-y", "#c\n", "\n", "é", "thenx", "OR", ".5"]  # fmt: skip
    rng = random.Random(0)
    failed = 0
    for _ in range(300):
        text = rng.choice(texts)
        at = rng.randrange(len(text) + 1)
        if rng.random() < 0.5:
            text = text[:at] + rng.choice(pieces) + text[at:]
        else:
            text = text[:at] + text[at + rng.randint(1, 8) :]
        expected = outcome(ref, text)
        failed += isinstance(expected[0], str)
        assert outcome(ours, text) == expected, text
    assert failed > 100  # most variants are errors: the error paths are compared


def test_the_lexer_reads_the_grammar_not_a_copy_of_it():
    # A terminal changed in the grammar text is what the lexer then reads.
    changed = grammar_text().replace('IS: "is"i', 'IS: "est"i')
    parser = lark.Lark(changed, parser="lalr", lexer=KfrLexer, maybe_placeholders=False)
    tree = parser.parse("IF a est b THEN c est d")
    assert [t.type for t in tree.scan_values(lambda v: isinstance(v, lark.Token))].count("IS") == 2


def test_positions_survive_a_bom_and_crlf():
    tree, diagnostics = parse_syntax("\ufeffknowledge k\r\nIF x IS s\r\n  THEN a IS b\r\n")
    assert tree is not None and diagnostics == []
    rule = tree.items[-1]
    assert (rule.span.line, rule.span.column, rule.span.end_line) == (2, 1, 3)
    assert (rule.consequents[0].term.span.line, rule.consequents[0].term.span.column) == (3, 13)


# A small grammar where a token may begin with what a comment begins with ('#!'), or
# with white space (INDENT): there the ignored text cannot be stepped over in one match.
OVERLAP = r"""
start: item*
item: NAME | PRAGMA | "(" INDENT ")"
NAME: /[a-z]+/
PRAGMA: /#![a-z]+/
INDENT: /\t+/
COMMENT: /#[^\n]*/
WS: /[ \t\n]+/
%ignore WS
%ignore COMMENT
"""


def test_ignored_text_is_stepped_over_only_where_no_token_could_begin():
    ref = lark.Lark(OVERLAP, parser="lalr", lexer="contextual", maybe_placeholders=False)
    ours = lark.Lark(OVERLAP, parser="lalr", lexer=KfrLexer, maybe_placeholders=False)
    texts = ["a #!b # c\n d", "#!x\n#y\nz", "( \t)", "(\t)", "a\n\n  #c", "", "  # only",
             "a ( \t)", "a $", "#!", "a\n#!b\t( x"]  # fmt: skip
    for text in texts:
        assert outcome(ours, text) == outcome(ref, text), text
    # the kfr grammar has no such overlap: every state's scanner steps over in one match
    parse_syntax(ROOT.joinpath("rules", "cartpole.kfr").read_text(encoding="utf-8"))
    from kfdqn.dsl.parser import _parser

    scanners = _parser().parser.lexer.by_accepts.values()
    assert scanners and all(s.skip is not None for s in scanners)
    overlapping = ours.parser.lexer.by_accepts.values()
    assert any(s.skip is None for s in overlapping)
