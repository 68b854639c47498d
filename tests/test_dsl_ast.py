"""The syntax tree's fast constructors and its spans behave as the dataclass nodes do."""

from __future__ import annotations

import dataclasses
import pickle

from kfdqn.dsl import ast
from kfdqn.dsl.parser import parse_syntax

SPAN = ast.Span(1, 2, 1, 5, 1, 4)


def _made() -> list[tuple[object, object]]:
    """Each node made by its `make`, beside the same node made by its constructor."""
    name = ast.Name.make("x", SPAN)
    term = ast.Name.make("large", SPAN)
    cond = ast.Is.make(name, term, ("very",), True, SPAN)
    value = ast.Number(0.5, "0.5")
    cons = ast.Consequent.make(name, term, value, SPAN)
    rule = ast.Rule.make(cond, (cons,), name, None, SPAN)
    both = ast.And.make((cond, cond), SPAN)
    return [
        (name, ast.Name("x", SPAN)),
        (cond, ast.Is(ast.Name("x"), ast.Name("large"), ("very",), True, SPAN)),
        (both, ast.And((cond, cond), SPAN)),
        (cons, ast.Consequent(ast.Name("x"), ast.Name("large"), value, SPAN)),
        (rule, ast.Rule(cond, (cons,), ast.Name("x"), None, span=SPAN)),
    ]


def test_each_make_sets_every_field_of_its_class():
    for made, built in _made():
        fields = {f.name for f in dataclasses.fields(type(made))}
        # nodes keep their fields in slots: a field `make` forgot is not there at all
        assert not hasattr(made, "__dict__"), type(made).__name__
        assert {f for f in fields if hasattr(made, f)} == fields, type(made).__name__
        assert made == built and hash(made) == hash(built)
        assert repr(made) == repr(built)
        assert made.span is SPAN


def test_made_nodes_stay_frozen_and_replaceable():
    name = ast.Name.make("x", SPAN)
    try:
        name.text = "y"  # type: ignore[misc]
    except dataclasses.FrozenInstanceError:
        pass
    else:
        raise AssertionError("a made node could be changed")
    assert dataclasses.replace(name, text="y") == ast.Name("y")


def test_span_fields_equality_and_pickling():
    span = ast.Span(3, 4, 3, 9, 20, 25)
    assert (span.line, span.column, span.end_line, span.end_column) == (3, 4, 3, 9)
    assert (span.start, span.end) == (20, 25)
    assert span == ast.Span(3, 4, 3, 9, 20, 25) and span != ast.NO_SPAN
    assert repr(span) == "Span(line=3, column=4, end_line=3, end_column=9, start=20, end=25)"
    assert pickle.loads(pickle.dumps(span)) == span


def test_parsed_rule_nodes_equal_constructed_ones():
    text = "knowledge k\nrule r: IF x IS very left THEN a IS large\n"
    tree, diagnostics = parse_syntax(text)
    assert tree is not None and not diagnostics
    rule = tree.rules[0]
    expected = ast.Rule(
        ast.Is(ast.Name("x"), ast.Name("left"), ("very",), False),
        (ast.Consequent(ast.Name("a"), ast.Name("large")),),
        ast.Name("r"),
    )
    assert rule == expected
    assert rule.antecedent.set.span == ast.Span(2, 22, 2, 26, 33, 37)
    assert text[rule.span.start : rule.span.end] == text.splitlines()[1]
