"""The parser: the contract's example, every extension, precedence, spans, comments,
and hostile input (deep nesting, huge lines)."""

from __future__ import annotations

from pathlib import Path

import pytest

from kfdqn.dsl import ast as A
from kfdqn.dsl import dumps, loads, parse
from kfdqn.dsl.grammar import grammar_text
from kfdqn.dsl.parser import parse_syntax
from kfdqn.dsl.semantics import initial_theta

ROOT = Path(__file__).resolve().parents[1]

CONTRACT_EXAMPLE = """\
# CartPole: move the cart towards the side the pole falls to.
knowledge cartpole for CartPole-v1

input pole_angle = obs[2] in [-0.21, 0.21] {
    left  = gaussian(-0.1, 0.07)      # gaussian(center, sigma)
    right = gaussian(0.1, 0.07)
}
input pole_velocity = obs[3] in [-2.0, 2.0] {
    left  = gaussian(-1.0, 0.8)
    right = gaussian(1.0, 0.8)
}

action move_left  = 0
action move_right = 1

output {
    small = 0.0                       # a number is the consequent's center
    large = 1.0
    default small                     # score of an action a rule does not name
}

rule lean_left_falling_left:
    IF pole_angle IS left AND pole_velocity IS left THEN move_left IS large
rule lean_right_falling_right:
    IF pole_angle IS right AND pole_velocity IS right
    THEN move_right IS large AND move_left IS small
IF pole_angle IS left AND pole_velocity IS right THEN move_right IS large
"""


def syntax(text: str) -> A.KnowledgeFile:
    tree, diagnostics = parse_syntax(text)
    assert tree is not None, diagnostics
    return tree


def condition(text: str) -> A.Antecedent:
    return syntax(f"IF {text} THEN a IS b").rules[0].antecedent


def is_(i: str, s: str, hedges=(), negated=False) -> A.Is:
    return A.Is(A.Name(i), A.Name(s), tuple(hedges), negated)


def test_contract_example():
    tree = loads(CONTRACT_EXAMPLE, "example.kfr")
    assert tree.header.name.text == "cartpole" and tree.header.env.text == "CartPole-v1"
    assert [i.name.text for i in tree.inputs] == ["pole_angle", "pole_velocity"]
    assert tree.inputs[0].expr == A.ObsIndex(2)
    assert (tree.inputs[0].lo.value, tree.inputs[0].hi.value) == (-0.21, 0.21)
    left = tree.inputs[0].sets[0]
    assert left.mf.kind == "gaussian" and [p.value.value for p in left.mf.params] == [-0.1, 0.07]
    assert [(a.name.text, a.index) for a in tree.actions] == [("move_left", 0), ("move_right", 1)]
    assert tree.output.default.text == "small"
    assert [t.value.value for t in tree.output.terms] == [0.0, 1.0]
    rules = tree.rules
    assert [A.rule_label(r, k) for k, r in enumerate(rules)] == [
        "lean_left_falling_left", "lean_right_falling_right", "#2"]  # fmt: skip
    assert rules[1].consequents[1] == A.Consequent(A.Name("move_left"), A.Name("small"))
    assert rules[0].antecedent == A.And((is_("pole_angle", "left"), is_("pole_velocity", "left")))


def test_contract_example_theta():
    tree = loads(CONTRACT_EXAMPLE)
    assert initial_theta(tree) == [[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]]
    assert initial_theta(tree, n_actions=3)[2] == [0.0, 0.0, 0.0]


def test_keywords_are_case_insensitive():
    lower = syntax("knowledge k for E-v0\ninput x = OBS[0] IN [0, 1] { a = GAUSSIAN(0, 1) }\n"
                   "Action go = 0\nOUTPUT { s = 0 DEFAULT s }\n"
                   "if x is not VERY a or x Is a then go IS s with 1")  # fmt: skip
    upper = syntax("KNOWLEDGE k FOR E-v0\nINPUT x = obs[0] in [0, 1] { a = gaussian(0, 1) }\n"
                   "action go = 0\noutput { s = 0 default s }\n"
                   "IF x IS NOT very a OR x IS a THEN go IS s WITH 1")  # fmt: skip
    assert lower == upper


def test_and_binds_tighter_than_or_and_not_tighter_than_and():
    a, b, c = is_("x", "a"), is_("y", "b"), is_("z", "c")
    assert condition("x IS a OR y IS b AND z IS c") == A.Or((a, A.And((b, c))))
    assert condition("x IS a AND y IS b OR z IS c") == A.Or((A.And((a, b)), c))
    assert condition("NOT x IS a AND y IS b") == A.And((A.Not(a), b))
    assert condition("NOT (x IS a AND y IS b)") == A.Not(A.And((a, b)))
    assert condition("(x IS a OR y IS b) AND z IS c") == A.And((A.Or((a, b)), c))
    assert condition("x IS a AND y IS b AND z IS c") == A.And((a, b, c))
    assert condition("((x IS a))") == a


def test_hedges_and_negation():
    assert condition("x IS very somewhat a") == is_("x", "a", ("very", "somewhat"))
    assert condition("x IS NOT very a") == is_("x", "a", ("very",), True)
    assert condition("x IS not_a") == is_("x", "not_a")  # a name that starts like a keyword
    assert condition("x IS veryfast") == is_("x", "veryfast")


def test_extensions():
    tree = syntax(
        "option or = probsum\n"
        "input d = min(obs[1:4]) in [0, 5] { near = learned triangle(a=0, b=0, c=1) }\n"
        "input s = abs(obs[-1]) in [0, 1] { fast = sigmoid(0.5, 10) }\n"
        "action a = 0 { small = 0.0 large = 1.0 default small }\n"
        "rule r: IF d IS near THEN a IS large @ 0.91 WITH 0.5\n"
    )
    assert tree.options[0] == A.Option(A.Name("or"), A.Name("probsum"))
    near = tree.inputs[0].sets[0]
    assert near.learned and [p.name.text for p in near.mf.params] == ["a", "b", "c"]
    assert tree.inputs[0].expr == A.Feature("min", A.ObsSlice(1, 4))
    assert tree.inputs[1].expr == A.Abs(A.ObsIndex(-1))
    assert tree.actions[0].terms.default.text == "small"
    rule = tree.rules[0]
    assert rule.consequents[0].value.value == 0.91 and rule.weight.value == 0.5


def test_fast_path_and_word_by_word_path_agree():
    plain = "rule r: IF x IS a AND y IS NOT very b THEN p IS l @ 1.5 AND q IS s WITH 0.25\n"
    # a comment inside the rule forces the word-by-word grammar
    slow = "rule r: IF x IS a # c\n AND y IS NOT very b THEN p IS l @ 1.5 AND q IS s WITH 0.25\n"
    fast_tree, slow_tree = syntax(plain), syntax(slow)
    assert dataclass_replace_comments(slow_tree) == fast_tree
    assert slow_tree.rules[0].comments == ("# c",)


def dataclass_replace_comments(tree: A.KnowledgeFile) -> A.KnowledgeFile:
    import dataclasses

    return dataclasses.replace(
        tree, items=tuple(dataclasses.replace(i, comments=()) for i in tree.items)
    )


@pytest.mark.parametrize(
    "text",
    [
        "rule r:\n    IF x IS a AND\n  y IS b\n    THEN p IS l\n",  # fast path, multi-line
        "rule r:\n    IF x IS a AND # c\n  y IS b\n    THEN p IS l\n",  # word by word
    ],
)
def test_spans_point_at_the_names(text: str):
    tree = syntax(text)
    rule = tree.rules[0]
    lines = text.splitlines()

    def at(span: A.Span) -> str:
        assert span.line == span.end_line
        return lines[span.line - 1][span.column - 1 : span.end_column - 1]

    y = rule.antecedent.operands[1]
    assert (y.input.span.line, at(y.input.span), at(y.set.span)) == (3, "y", "b")
    assert at(rule.consequents[0].term.span) == "l"
    assert at(rule.name.span) == "r"
    assert rule.span.start == 0 and text[rule.span.start : rule.span.end].endswith("THEN p IS l")


def test_comments_are_kept_in_place():
    tree = syntax(CONTRACT_EXAMPLE)
    assert tree.header.comments == (
        "# CartPole: move the cart towards the side the pole falls to.",
    )
    assert tree.inputs[0].sets[0].trailing_comment == "# gaussian(center, sigma)"
    assert tree.output.terms[0].trailing_comment == "# a number is the consequent's center"
    assert tree.output.default_trailing_comment == "# score of an action a rule does not name"
    printed = dumps(tree)
    for line in CONTRACT_EXAMPLE.splitlines():
        if "#" in line:
            assert line[line.index("#") :] in printed


def test_author_order_is_kept():
    text = (
        "IF x IS a THEN p IS l\naction p = 0\ninput x = obs[0] in [0, 1] { a = gaussian(0, 1) }\n"
    )
    tree = syntax(text)
    assert [type(i).__name__ for i in tree.items] == ["Rule", "Action", "Input"]
    assert [type(i).__name__ for i in syntax(dumps(tree)).items] == ["Rule", "Action", "Input"]


def test_names_that_are_keywords_elsewhere():
    tree = syntax(
        "input input = obs[0] in [0, 1] { max = gaussian(0, 1) }\naction output = 0\n"
        "output { small = 0 default small }\nIF input IS max THEN output IS small\n"
    )
    assert tree.rules[0].antecedent == is_("input", "max")
    assert syntax(dumps(tree)) == tree


def test_very_deep_nesting_is_a_diagnostic_not_a_crash():
    deep = "IF " + "NOT (" * 5000 + "x IS a" + ")" * 5000 + " THEN p IS l"
    tree, diagnostics = parse(deep)
    assert tree is None and [d.code for d in diagnostics] == ["KFR004"]
    parens = "IF " + "(" * 5000 + "x IS a" + ")" * 5000 + " THEN p IS l"
    tree, _ = parse_syntax(parens)  # parentheses alone add no depth
    assert tree is not None and tree.rules[0].antecedent == is_("x", "a")
    unclosed = "IF " + "(" * 5000 + "x IS a THEN p IS l"
    tree, diagnostics = parse(unclosed)
    assert tree is None and diagnostics[0].code in {"KFR001", "KFR002"}


def test_huge_line():
    long_comment = "# " + "x" * 10_000_000 + "\nIF x IS a THEN p IS l\n"
    tree, _ = parse_syntax(long_comment)
    assert tree is not None and len(tree.rules[0].comments[0]) == 10_000_002
    garbage = "x" * 10_000_000
    tree, diagnostics = parse(garbage)
    assert tree is None and diagnostics[0].code in {"KFR001", "KFR002"}
    assert len(diagnostics[0].message) < 300


def test_grammar_is_the_repository_file():
    assert grammar_text() == (ROOT / "grammar" / "kfr.lark").read_text(encoding="utf-8")


THETA_FILE = """\
input x = obs[0] in [-1, 1] { neg = gaussian(-0.5, 0.5) pos = gaussian(0.5, 0.5) }
action l = 0 { large = 2.0 tiny = -1.0 default tiny }
action r = 2
output { small = 0.0 large = 1.0 default small }
IF x IS neg THEN l IS large
IF x IS pos THEN r IS large AND l IS large @ 0.25
IF x IS NOT pos THEN r IS small
"""


def test_theta_semantics_per_action_terms_learned_values_and_defaults():
    tree = loads(THETA_FILE)
    theta = initial_theta(tree)
    assert theta == [
        [2.0, 0.25, -1.0],  # l: its own `large`, the @ value, its own default `tiny`
        [0.0, 0.0, 0.0],  # index 1: declared by no action, the shared default
        [0.0, 1.0, 0.0],  # r: shared default, shared `large`, `small`
    ]


def test_theta_agrees_with_the_compiled_module():
    pytest.importorskip("torch")
    from kfdqn.fuzzy import compile_knowledge

    for tree in (loads(THETA_FILE), loads((ROOT / "rules" / "cartpole.kfr").read_text())):
        module = compile_knowledge(tree)
        expected = initial_theta(tree, n_actions=module.theta.shape[0])
        assert module.theta.detach().tolist() == expected


def test_importing_the_language_and_parsing_load_no_torch():
    """`kfdqn.dsl` (parser, checks, printer) must stay usable without torch: linting a
    file in a fresh process imports neither torch nor gymnasium."""
    import subprocess
    import sys

    probe = (
        "import sys\n"
        "import kfdqn.dsl\n"
        "from kfdqn.dsl import parse, dumps\n"
        "tree, found = parse(open(sys.argv[1], encoding='utf-8').read())\n"
        "dumps(tree)\n"
        "print(sorted(m for m in ('torch', 'gymnasium') if m in sys.modules))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe, str(ROOT / "rules" / "cartpole.kfr")],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert out.stdout.strip() == "[]", out.stderr


# What a syntax error in a rule says it expected. The grammar collects the operands of
# AND / OR and the consequents by productions written for speed (grammar/kfr.lark);
# these messages are what the parser said before, and a change to those productions
# must not change them.
RULE_ERRORS = [
    ("IF x IS a AND y IS b ) THEN c IS d", (2, 22, "unexpected ')'; expected THEN")),
    ("IF x IS a ) THEN c IS d", (2, 11, "unexpected ')'; expected THEN")),
    ("IF (x IS a AND y IS b THEN c IS d", (2, 23, "unexpected 'THEN'; expected ')'")),
    ("IF (x IS a OR y IS b THEN c IS d", (2, 22, "unexpected 'THEN'; expected ')'")),
    ("IF x IS a THEN", (2, 15, "unexpected end of file; expected a consequent (ACTION IS TERM)")),
    ("IF x IS a THEN c IS d AND", (2, 26, "unexpected end of file; expected a name")),
    ("IF x IS a AND THEN c IS d", (2, 20, "unexpected 'c'; expected IS")),
    ("IF x IS a THEN c IS d e IS f",
     (2, 23, "unexpected 'e'; expected '@', AND, WITH or a new item")),
    ("IF x IS a THEN c IS d WITH", (2, 27, "unexpected end of file; expected a number")),
    ("rule r: IF x IS a AND y IS b OR z IS c ] THEN c IS d",
     (2, 40, "unexpected ']'; expected ')', AND, OR or THEN")),
]  # fmt: skip


@pytest.mark.parametrize(("rule", "said"), RULE_ERRORS, ids=[r for r, _ in RULE_ERRORS])
def test_syntax_errors_in_rules_say_what_was_expected(rule: str, said: tuple):
    tree, diagnostics = parse_syntax(f"knowledge k\n{rule}\n")
    assert tree is None
    first = diagnostics[0]
    assert (first.span.line, first.span.column, first.message) == said
