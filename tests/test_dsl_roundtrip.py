"""Property tests: generated trees round-trip through the printer; random and mutated
texts give diagnostics, never exceptions; formatting never changes what a file means."""

from __future__ import annotations

from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kfdqn.dsl import ast as A
from kfdqn.dsl import dumps, parse
from kfdqn.dsl.parser import parse_syntax

ROOT = Path(__file__).resolve().parents[1]
# The shipped rules and the example rule files.
SHIPPED = sorted([*(ROOT / "rules").glob("*.kfr"), *(ROOT / "examples").glob("*.kfr")])

KEYWORDS = {
    "knowledge", "for", "option", "input", "in", "obs", "min", "max", "mean", "abs",
    "learned", "action", "output", "default", "rule", "if", "then", "and", "or", "not",
    "is", "very", "somewhat", "with",
}  # fmt: skip

SETTINGS = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,  # the suite is deterministic
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

names = st.from_regex(r"\A[A-Za-z_][A-Za-z0-9_]{0,7}\Z").filter(lambda s: s.lower() not in KEYWORDS)
env_ids = st.from_regex(r"\A[A-Za-z_][A-Za-z0-9_.:/-]{0,12}\Z")
comment_text = st.text(
    alphabet=st.characters(blacklist_characters="\r\n", blacklist_categories=("Cs",)), max_size=20
)
comments = st.builds(lambda t: ("#" + t).rstrip(), comment_text)
comment_lists = st.lists(comments, max_size=2).map(tuple)
maybe_comment = st.none() | comments
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


def number_of(value: float, style: int) -> A.Number:
    """A Number as code would make it (no text) or as an author might write it."""
    if style == 0:
        return A.Number(value)
    text = f"{value:e}" if style == 1 else repr(value)
    return A.Number(float(text), text)


numbers = st.builds(number_of, finite, st.integers(0, 2))
small_ints = st.integers(-8, 20)


def name(text: str) -> A.Name:
    return A.Name(text)


name_nodes = names.map(name)

exprs = st.recursive(
    st.builds(A.ObsIndex, small_ints)
    | st.builds(
        A.Feature,
        st.sampled_from(["min", "max", "mean"]),
        st.builds(A.ObsSlice, st.none() | small_ints, st.none() | small_ints),
    ),
    lambda inner: st.builds(A.Abs, inner),
    max_leaves=3,
)


@st.composite
def membership_fns(draw) -> A.MembershipFn:
    kind = draw(st.sampled_from(sorted(A.MEMBERSHIP_PARAMS)))
    keys = A.MEMBERSHIP_PARAMS[kind]
    keyword = draw(st.booleans())
    params = tuple(A.Param(draw(numbers), A.Name(k) if keyword else None) for k in keys)
    return A.MembershipFn(kind, params)  # type: ignore[arg-type]


set_defs = st.builds(
    A.SetDef, name_nodes, membership_fns(), st.booleans(), comment_lists, maybe_comment
)
inputs = st.builds(
    A.Input,
    name_nodes,
    exprs,
    numbers,
    numbers,
    st.lists(set_defs, max_size=3).map(tuple),
    comment_lists,
    maybe_comment,
    end_comments=comment_lists,
)
terms = st.builds(A.OutputTerm, name_nodes, numbers, comment_lists, maybe_comment)


@st.composite
def term_blocks(draw, shared: bool) -> A.OutputBlock:
    default = draw(st.none() | name_nodes)
    return A.OutputBlock(
        tuple(draw(st.lists(terms, max_size=3))),
        default,
        comments=draw(comment_lists) if shared else (),
        trailing_comment=draw(maybe_comment) if shared else None,
        default_comments=draw(comment_lists) if default is not None else (),
        default_trailing_comment=draw(maybe_comment) if default is not None else None,
        end_comments=draw(comment_lists),
    )


actions = st.builds(
    A.Action,
    name_nodes,
    st.integers(-3, 12),
    st.none() | term_blocks(shared=False),
    comment_lists,
    maybe_comment,
)
atoms = st.builds(
    A.Is,
    name_nodes,
    name_nodes,
    st.lists(st.sampled_from(["very", "somewhat"]), max_size=2).map(tuple),
    st.booleans(),
)
antecedents = st.recursive(
    atoms,
    lambda inner: (
        st.builds(A.Not, inner)
        | st.builds(A.And, st.lists(inner, min_size=2, max_size=3).map(tuple))
        | st.builds(A.Or, st.lists(inner, min_size=2, max_size=3).map(tuple))
    ),
    max_leaves=6,
)
consequents = st.builds(A.Consequent, name_nodes, name_nodes, st.none() | numbers)
rules = st.builds(
    A.Rule,
    antecedents,
    st.lists(consequents, min_size=1, max_size=3).map(tuple),
    st.none() | name_nodes,
    st.none() | numbers,
    comment_lists,
    maybe_comment,
)
headers = st.builds(
    A.Header, name_nodes, st.none() | env_ids.map(name), comment_lists, maybe_comment
)
options = st.builds(A.Option, name_nodes, name_nodes, comment_lists, maybe_comment)
items = headers | options | inputs | actions | term_blocks(shared=True) | rules
files = st.builds(A.KnowledgeFile, st.lists(items, max_size=6).map(tuple), comment_lists)


@SETTINGS
@given(files)
def test_generated_trees_round_trip(tree: A.KnowledgeFile):
    text = dumps(tree)
    again, diagnostics = parse_syntax(text, "gen.kfr")
    assert diagnostics == [], (text, diagnostics)
    assert again == tree, text
    assert dumps(again) == text  # idempotent


@SETTINGS
@given(rules)
def test_generated_rules_round_trip_alone(rule: A.Rule):
    tree = A.KnowledgeFile((rule,))
    again, diagnostics = parse_syntax(dumps(tree))
    assert again == tree, (dumps(tree), diagnostics)


def test_shipped_files_print_idempotently_and_round_trip():
    assert SHIPPED, "rules/*.kfr missing"
    for path in SHIPPED:
        text = path.read_text(encoding="utf-8")
        tree, diagnostics = parse(text, str(path))
        assert tree is not None and not [d for d in diagnostics if d.is_error], diagnostics
        printed = dumps(tree)
        again = parse(printed)[0]
        assert again == tree, path.name
        assert dumps(again) == printed, path.name


def test_the_paper_rule_files_are_in_canonical_layout():
    for name in ("cartpole.kfr", "mountaincar.kfr"):
        text = (ROOT / "rules" / name).read_text(encoding="utf-8")
        assert dumps(parse(text)[0]) == text, f"{name} is not in canonical layout (kfdqn fmt)"


# ---------------------------------------------------------------- never an exception

SEEDS = [p.read_text(encoding="utf-8") for p in SHIPPED] + [
    "IF a IS very b OR NOT (c IS x AND d IS NOT somewhat y) THEN q IS r @ -0.5 WITH 0.5\n",
    "action a = 0 { s = 0 l = 1 default s }\ninput x = abs(mean(obs[1:3])) in [0, 1] {"
    " a = learned trapezoid(a=0, b=0.2, c=0.5, d=1) }\noption or = max\n",
]
PIECES = [
    "IF", "THEN", "AND", "OR", "NOT", "IS", "very", "(", ")", "{", "}", "[", "]", "=", ",",
    ":", "@", "#", "\n", " ", "1.5e", "-", "obs[", "gaussian(", "rule", "x", "0", "\x00",
    "\ufeff", "\r\n", "é", "WITH", "default", "9" * 5000, "1e999", "NOT (" * 120,
]  # fmt: skip


def _check_never_raises(text: str) -> None:
    tree, diagnostics = parse(text, "fuzz.kfr")
    if tree is None:
        assert any(d.is_error for d in diagnostics)
    for d in diagnostics:
        assert d.code and d.message and d.span.line >= 1
    if tree is not None:
        # what fmt would write parses back to the same tree
        again, syntax = parse_syntax(dumps(tree))
        assert again == tree, (text, syntax)


@SETTINGS
@given(st.text(max_size=300))
def test_random_text_gives_only_diagnostics(text: str):
    _check_never_raises(text)


@SETTINGS
@given(
    st.sampled_from(range(len(SEEDS))),
    st.lists(
        st.tuples(st.integers(0, 10_000), st.integers(0, 6), st.sampled_from(PIECES)),
        min_size=1,
        max_size=4,
    ),
)
def test_mutated_files_give_only_diagnostics(seed: int, edits: list[tuple[int, int, str]]):
    text = SEEDS[seed]
    for where, cut, piece in edits:
        at = where % (len(text) + 1)
        text = text[:at] + piece + text[at + cut :]
    _check_never_raises(text)


@SETTINGS
@given(st.binary(max_size=200))
def test_random_bytes_in_a_file_give_only_diagnostics(tmp_path_factory, data: bytes):
    from kfdqn.dsl import check_text

    path = tmp_path_factory.mktemp("bytes") / "f.kfr"
    path.write_bytes(data)
    text, tree, diagnostics = check_text(path)
    if tree is None:
        assert any(d.is_error for d in diagnostics)


WORDS = PIECES + sorted(KEYWORDS) + [
    "x", "a", "l", "gaussian", "triangle", "0.5", "-1", "2", "1e-3", "# c\n", "IS", "NOT",
]  # fmt: skip


@SETTINGS
@given(st.lists(st.sampled_from(WORDS), max_size=40), st.sampled_from([" ", "", "\n"]))
def test_token_soup_gives_only_diagnostics(words: list[str], sep: str):
    _check_never_raises(sep.join(words))
