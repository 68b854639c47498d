"""The distilled file's text: the user's text with three kinds of insertion, every other
character as it was (comments, layout, line ends, a BOM).

1. Above each rule the agent contradicts, a comment saying so (the rule stays).
2. After the file's last input, the suggested inputs some new rule reads.
3. At the end, the new rules in one block between two marker comments, each rule with
   its support and agreement as a trailing comment.

The inserted items are printed by the canonical printer (`kfdqn.dsl.printer`), so
`kfdqn fmt` leaves them as they are.
"""

from __future__ import annotations

from dataclasses import dataclass

from kfdqn.dsl import ast
from kfdqn.dsl.printer import format_item
from kfdqn.dsl.source import BOM
from kfdqn.export.patch import Patch, apply_patches

BEGIN_MARK = "# ---- kfdqn distill: suggested rules ----"
END_MARK = "# ---- kfdqn distill: end of suggested rules ----"
FLAG_PREFIX = "# kfdqn distill:"


@dataclass(frozen=True)
class Flag:
    rule: ast.Rule
    comment: str
    """One comment line, starting with `#`."""


def _after_line_of(text: str, offset: int) -> int:
    """The offset just past the end of the line holding `offset` (after its newline)."""
    newline = text.find("\n", offset)
    return len(text) if newline < 0 else newline + 1


def _line_start(text: str, offset: int) -> int:
    return text.rfind("\n", 0, offset) + 1


def render(source_text: str, tree: ast.KnowledgeFile, flags: list[Flag],
           new_inputs: list[ast.Input], block_comments: list[str],
           new_rules: list[ast.Rule]) -> str:
    """`source_text` (the text `tree` was parsed from, BOM allowed) with the insertions."""
    bom = source_text.startswith(BOM)
    text = source_text[len(BOM):] if bom else source_text
    newline = "\r\n" if "\r\n" in text else "\n"
    patches: list[Patch] = []
    for flag in flags:
        start = _line_start(text, flag.rule.span.start)
        indent = text[start:flag.rule.span.start]
        indent = indent if not indent.strip() else ""
        patches.append(Patch(start, start, indent + flag.comment + newline))

    if new_inputs:
        lines: list[str] = []
        for item in new_inputs:
            lines += [""] + format_item(item)
        chunk = newline.join(lines) + newline
        inputs = tree.inputs
        if inputs:
            at = _after_line_of(text, inputs[-1].span.end)
            if at == len(text) and not text.endswith("\n"):
                chunk = newline + chunk
            patches.append(Patch(at, at, chunk))
        else:  # a file of actions only: the inputs open the block
            block_comments = [*lines[1:], "", *block_comments]
    out = apply_patches(text, patches)
    if not out.endswith("\n") and out:
        out += newline
    block = ["", BEGIN_MARK, *block_comments]
    for rule in new_rules:
        block += format_item(rule)
    block.append(END_MARK)
    out += newline.join(block) + newline
    return (BOM if bom else "") + out
