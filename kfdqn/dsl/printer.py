"""AST → text in the canonical layout, comments kept, items in the author's order.

The layout depends only on the tree (never on how the source was laid out), so
printing is idempotent and `loads(dumps(tree)) == tree`:

- one blank line between items of different kinds, and around every block
  (`input`, `output`, an action with its own terms); consecutive actions, options and
  rules stay together, unless a rule or action carries leading comments;
- blocks indent by four spaces; within a block the `=` signs line up and trailing
  comments start in one column;
- a rule sits on one line when that fits in 100 columns; otherwise its IF, THEN and
  WITH parts each get a line, indented by four spaces;
- numbers keep the author's spelling (`1e-3` stays `1e-3`); numbers made in code are
  written with Python's shortest round-tripping repr;
- keywords are written in the contract's case: declarations in lower case, rule
  keywords (IF THEN AND OR NOT IS WITH) in upper case, hedges in lower case.

Each comment string holds its leading `#`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence

from kfdqn.dsl.ast import (
    Abs,
    Action,
    And,
    Antecedent,
    Consequent,
    Feature,
    Header,
    Input,
    InputExpr,
    Is,
    Item,
    KnowledgeFile,
    MembershipFn,
    Not,
    Number,
    ObsIndex,
    ObsSlice,
    Option,
    Or,
    OutputBlock,
    Rule,
)

MAX_WIDTH = 100
_LEARNED = {True: "learned ", False: ""}
INDENT = "    "

_NUMBER_RE = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")


def format_number(number: Number) -> str:
    """The author's spelling when it still means the value; else a round-tripping repr."""
    text = number.text
    if text and _NUMBER_RE.match(text):
        try:
            if float(text) == number.value:
                return text
        except ValueError:
            pass
    return format_float(number.value)


def format_float(value: float) -> str:
    if math.isinf(value):
        return "1e999" if value > 0 else "-1e999"
    text = repr(float(value))
    return text


def format_expr(expr: InputExpr) -> str:
    if isinstance(expr, ObsIndex):
        return f"obs[{expr.index}]"
    if isinstance(expr, Feature):
        return f"{expr.func}({format_slice(expr.arg)})"
    if isinstance(expr, Abs):
        return f"abs({format_expr(expr.arg)})"
    raise TypeError(f"not an input expression: {expr!r}")


def format_slice(s: ObsSlice) -> str:
    lo = "" if s.start is None else str(s.start)
    hi = "" if s.stop is None else str(s.stop)
    return f"obs[{lo}:{hi}]"


def format_mf(mf: MembershipFn) -> str:
    args = []
    for p in mf.params:
        value = format_number(p.value)
        args.append(f"{p.name.text}={value}" if p.name is not None else value)
    return f"{mf.kind}({', '.join(args)})"


def format_antecedent(a: Antecedent) -> str:
    if isinstance(a, Is):
        words = [a.input.text, "IS"]
        if a.negated:
            words.append("NOT")
        words.extend(a.hedges)
        words.append(a.set.text)
        return " ".join(words)
    if isinstance(a, Not):
        inner = format_antecedent(a.operand)
        return f"NOT ({inner})" if isinstance(a.operand, (And, Or)) else f"NOT {inner}"
    if isinstance(a, And):
        # NOT and IS bind tighter than AND; a nested AND or any OR needs parentheses.
        return " AND ".join(
            f"({format_antecedent(o)})" if isinstance(o, (And, Or)) else format_antecedent(o)
            for o in a.operands
        )
    if isinstance(a, Or):
        return " OR ".join(
            f"({format_antecedent(o)})" if isinstance(o, Or) else format_antecedent(o)
            for o in a.operands
        )
    raise TypeError(f"not a condition: {a!r}")


def format_consequent(c: Consequent) -> str:
    text = f"{c.action.text} IS {c.term.text}"
    if c.value is not None:
        text += f" @ {format_number(c.value)}"
    return text


def _with_comment(line: str, comment: str | None, column: int = 0) -> str:
    if comment is None:
        return line
    return line.ljust(max(column, len(line) + 2)) + comment


def _comment_column(lines: Iterable[str]) -> int:
    """One column for the trailing comments of a block: after its longest line."""
    widest = max((len(x) for x in lines), default=0)
    return min(widest + 2, 60)


def _comment_lines(comments: Sequence[str], indent: str = "") -> list[str]:
    return [indent + c for c in comments]


def format_rule(rule: Rule) -> list[str]:
    head = f"rule {rule.name.text}:" if rule.name is not None else ""
    condition = "IF " + format_antecedent(rule.antecedent)
    action = "THEN " + " AND ".join(format_consequent(c) for c in rule.consequents)
    weight = f"WITH {format_number(rule.weight)}" if rule.weight is not None else ""
    parts = [p for p in (condition, action, weight) if p]
    one_line = " ".join(([head] if head else []) + parts)
    tail = f"  {rule.trailing_comment}" if rule.trailing_comment else ""
    if len(one_line) + len(tail) <= MAX_WIDTH:
        lines = [one_line]
    elif head:
        lines = [head] + [INDENT + p for p in parts]
    else:
        lines = [parts[0]] + [INDENT + p for p in parts[1:]]
    lines[-1] = _with_comment(lines[-1], rule.trailing_comment)
    return _comment_lines(rule.comments) + lines


def _block_body(block: OutputBlock) -> list[str]:
    width = max((len(t.name.text) for t in block.terms), default=0)
    rows = [f"{INDENT}{t.name.text.ljust(width)} = {format_number(t.value)}" for t in block.terms]
    default_row = f"{INDENT}default {block.default.text}" if block.default is not None else None
    column = _comment_column(rows + ([default_row] if default_row else []))
    lines: list[str] = []
    for term, row in zip(block.terms, rows, strict=False):
        lines += _comment_lines(term.comments, INDENT)
        lines.append(_with_comment(row, term.trailing_comment, column))
    if default_row is not None:
        lines += _comment_lines(block.default_comments, INDENT)
        lines.append(_with_comment(default_row, block.default_trailing_comment, column))
    lines += _comment_lines(block.end_comments, INDENT)
    return lines


def format_item(item: Item) -> list[str]:
    if isinstance(item, Header):
        line = f"knowledge {item.name.text}"
        if item.env is not None:
            line += f" for {item.env.text}"
        return _comment_lines(item.comments) + [_with_comment(line, item.trailing_comment)]
    if isinstance(item, Option):
        line = f"option {item.name.text} = {item.value.text}"
        return _comment_lines(item.comments) + [_with_comment(line, item.trailing_comment)]
    if isinstance(item, Input):
        head = (
            f"input {item.name.text} = {format_expr(item.expr)} "
            f"in [{format_number(item.lo)}, {format_number(item.hi)}] {{"
        )
        width = max((len(s.name.text) for s in item.sets), default=0)
        rows = [
            f"{INDENT}{s.name.text.ljust(width)} = {_LEARNED[s.learned]}{format_mf(s.mf)}"
            for s in item.sets
        ]
        column = _comment_column(rows)
        lines = _comment_lines(item.comments) + [_with_comment(head, item.trailing_comment)]
        for s, row in zip(item.sets, rows, strict=False):
            lines += _comment_lines(s.comments, INDENT)
            lines.append(_with_comment(row, s.trailing_comment, column))
        lines += _comment_lines(item.end_comments, INDENT)
        return lines + ["}"]
    if isinstance(item, Action):
        line = f"action {item.name.text} = {item.index}"
        if item.terms is None:
            return _comment_lines(item.comments) + [_with_comment(line, item.trailing_comment)]
        lines = _comment_lines(item.comments) + [_with_comment(line + " {", item.trailing_comment)]
        return lines + _block_body(item.terms) + ["}"]
    if isinstance(item, OutputBlock):
        lines = _comment_lines(item.comments) + [_with_comment("output {", item.trailing_comment)]
        return lines + _block_body(item) + ["}"]
    if isinstance(item, Rule):
        return format_rule(item)
    raise TypeError(f"not an item: {item!r}")


def _is_block(item: Item) -> bool:
    return isinstance(item, (Input, OutputBlock)) or (
        isinstance(item, Action) and item.terms is not None
    )


def _blank_between(prev: Item, item: Item) -> bool:
    if _is_block(prev) or _is_block(item) or type(prev) is not type(item):
        return True
    return bool(item.comments)


def _align_actions(items: Sequence[Item]) -> dict[int, int]:
    """Name width per run of consecutive one-line actions, so their `=` line up."""
    widths: dict[int, int] = {}
    run: list[int] = []

    def close() -> None:
        width = max((len(items[i].name.text) for i in run), default=0)  # type: ignore[union-attr]
        for i in run:
            widths[i] = width
        run.clear()

    for i, item in enumerate(items):
        if isinstance(item, Action) and item.terms is None and (not run or not item.comments):
            run.append(i)
        else:
            close()
            if isinstance(item, Action) and item.terms is None:
                run.append(i)
    close()
    return widths


def dumps(tree: KnowledgeFile) -> str:
    """The canonical text of a tree (ends with one newline; empty tree → comments only)."""
    lines: list[str] = []
    widths = _align_actions(tree.items)
    prev: Item | None = None
    for i, item in enumerate(tree.items):
        if prev is not None and _blank_between(prev, item):
            lines.append("")
        if isinstance(item, Action) and item.terms is None:
            line = f"action {item.name.text.ljust(widths.get(i, 0))} = {item.index}"
            lines += _comment_lines(item.comments) + [_with_comment(line, item.trailing_comment)]
        else:
            lines += format_item(item)
        prev = item
    if tree.trailing_comments:
        if lines:
            lines.append("")
        lines += list(tree.trailing_comments)
    return "\n".join(lines) + "\n" if lines else ""
