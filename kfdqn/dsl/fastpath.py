"""The fast-path terminals of grammar/kfr.lark, with capture groups for the parser.

A plain rule (`[rule NAME:] IF c AND c ... THEN a IS t [@ v] AND ... [WITH w]`, where
each condition is `input IS [NOT] [very|somewhat ...] set`) is lexed as one token, and
so are plain conjunctions, condition lists, consequent lists and rule heads inside
longer forms. The parser splits those tokens with the patterns below. They match
exactly what the grammar's terminals match: the grammar holds the same patterns with
every capture group made non-capturing (`grammar_lines()` prints them; a test checks
that grammar/kfr.lark holds exactly these lines).

Lexing a 10,000-rule file as 10,000 tokens instead of ~300,000 is what keeps
`kfdqn lint` of such a file within its time budget.
"""

from __future__ import annotations

import re

RESERVED_WORDS = ("not", "very", "somewhat", "and", "or", "then", "with", "is", "if", "rule",
                  "default")  # fmt: skip

_W = r"(?!(?:" + "|".join(RESERVED_WORDS) + r")\b)([a-z_][a-z0-9_]*)"
NUMBER = r"[+-]?(?:[0-9]|\.[0-9])[0-9a-z_.]*(?:(?<=e)[+-][0-9a-z_.]*)?"
"""Loose on purpose, like the grammar's NUMBER: the parser validates the exact form."""


def _plain(pattern: str) -> str:
    """The same pattern with every capture group made non-capturing."""
    return re.sub(r"\((?!\?)", "(?:", pattern)


CONDITION = _W + r"\s+is\s+(not\s+)?((?:(?:very|somewhat)\s+)*)" + _W
CONSEQUENT = _W + r"\s+is\s+" + _W + r"(?:\s*@\s*(" + NUMBER + r"))?"
CONJUNCTION = _plain(CONDITION) + r"(?:\s+and\s+" + _plain(CONDITION) + r")*"
CONSEQUENTS = _plain(CONSEQUENT) + r"(?:\s+and\s+" + _plain(CONSEQUENT) + r")*"
RULE_HEAD = r"rule\s+" + _W + r"\s*:"
# A whole plain rule. It must end where the rule ends: not inside a name or number,
# and not where a longer rule would go on (AND, WITH, @); otherwise the text falls
# back to the word-by-word grammar, whose errors are precise.
_RULE_END = r"(?!\s*(?:and\b|with\b|@))(?=\s|#|\Z)"
PLAIN_RULE = (
    r"(?:rule\s+" + _W + r"\s*:\s*)?if\s+(" + CONJUNCTION + r")\s+then\s+(" + CONSEQUENTS + r")"
    r"(?:\s+with\s+(" + NUMBER + r"))?" + _RULE_END
)

# name → (pattern, Lark priority); the order is the grammar's.
TERMINALS: dict[str, tuple[str, int]] = {
    "PLAIN_RULE": (PLAIN_RULE, 4),
    "CONDITION": (CONDITION, 2),
    "CONJUNCTION": (CONJUNCTION + r"(?=\s+then\b)", 3),
    "CONSEQUENTS": (CONSEQUENTS, 3),
    "RULE_HEAD": (RULE_HEAD, 3),
}

FLAGS = re.IGNORECASE
CONDITION_RE = re.compile(CONDITION, FLAGS)  # groups: input, NOT, hedges, set
CONSEQUENT_RE = re.compile(CONSEQUENT, FLAGS)  # groups: action, term, @ value
RULE_HEAD_RE = re.compile(RULE_HEAD, FLAGS)  # group: name
PLAIN_RULE_RE = re.compile(PLAIN_RULE, FLAGS)  # groups: name, conditions, consequents, weight


def grammar_lines() -> list[str]:
    """The terminal definitions as they appear in grammar/kfr.lark."""
    return [f"{name}.{prio}: /{_plain(pattern)}/i" for name, (pattern, prio) in TERMINALS.items()]


if __name__ == "__main__":  # regenerate the grammar's fast-path block
    print("\n".join(grammar_lines()))
