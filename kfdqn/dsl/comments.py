"""Comments → nodes: where each `# …` of a parsed file belongs, so the printer can put
it back where the author had them.

The language has no string literals, so every `#` starts a comment that runs to the end
of its line: the comments are read from the text itself, after the parse. A comment
inside a block leads the entry after it (or trails the entry on its line); one between
items leads the next item; those after the last item close the file.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from typing import Any

from kfdqn.dsl.ast import Action, Input, Item, KnowledgeFile, OutputBlock, OutputTerm

Comment = tuple[int, int, str]
"""(offset, line, text without trailing white space)"""

_COMMENT_RE = re.compile(r"#[^\r\n]*")


def comments_of(text: str) -> list[Comment]:
    """Every comment of `text`, in order."""
    out = []
    line, seen = 1, 0
    for m in _COMMENT_RE.finditer(text):
        start = m.start()
        line += text.count("\n", seen, start)
        seen = start
        out.append((start, line, m.group().rstrip()))
    return out


def attach_comments(tree: KnowledgeFile, text: str) -> KnowledgeFile:
    """`tree` with the comments of `text` (the text it was parsed from) on its nodes."""
    comments = comments_of(text) if "#" in text else []
    if not comments:
        return tree
    items = list(tree.items)
    # Comments inside an item's span belong to that item; the rest sit between items.
    inside: list[list[Comment]] = [[] for _ in items]
    between: list[Comment] = []
    ii = 0
    for c in comments:
        while ii < len(items) and items[ii].span.end <= c[0]:
            ii += 1
        if ii < len(items) and items[ii].span.start <= c[0]:
            inside[ii].append(c)
        else:
            between.append(c)
    leading, trailing, _, closing = _distribute(between, items, -1)
    new_items = [
        _attach_item(item, leading[k], trailing[k], inside[k], text)
        for k, item in enumerate(items)
    ]
    return dataclasses.replace(tree, items=tuple(new_items), trailing_comments=tuple(closing))


def _distribute(
    comments: list[Comment], entries: Sequence[Any], open_line: int
) -> tuple[list[list[str]], list[str | None], str | None, list[str]]:
    """Share the comments of one block among its entries (in source order): a comment
    on the line where the previous entry ends is that entry's trailing comment (or the
    opening line's, before the first entry); other comments lead the next entry, or
    close the block after the last one."""
    leading: list[list[str]] = [[] for _ in entries]
    trailing: list[str | None] = [None] * len(entries)
    opening: str | None = None
    closing: list[str] = []
    ei = 0
    last = -1
    last_line = open_line
    for offset, line, text in comments:
        while ei < len(entries) and entries[ei].span.start < offset:
            last, last_line = ei, entries[ei].span.end_line
            ei += 1
        if line == last_line and last >= 0 and trailing[last] is None:
            trailing[last] = text
        elif line == last_line and last < 0 and opening is None:
            opening = text
        elif ei < len(entries):
            leading[ei].append(text)
        else:
            closing.append(text)
    return leading, trailing, opening, closing


def _opening_brace(item: Item, inner: list[Comment], text: str) -> tuple[int, int] | None:
    """(line, offset just after it) of the `{` that opens an item's block, None when the
    item has no block. It is the first `{` of the item outside its comments."""
    has_block = isinstance(item, (Input, OutputBlock)) or (
        isinstance(item, Action) and item.terms is not None
    )
    if not has_block:
        return None
    pos = item.span.start
    for offset, _, comment in inner:
        brace = text.find("{", pos, offset)
        if brace >= 0:
            break
        pos = offset + len(comment)
    else:
        brace = text.find("{", pos, item.span.end)
    return text.count("\n", 0, brace) + 1, brace + 1


def _attach_item(
    item: Item, leading: list[str], trailing: str | None, inner: list[Comment], text: str
) -> Item:
    if not leading and trailing is None and not inner:
        return item
    brace = _opening_brace(item, inner, text)
    if brace is None:  # no block: comments inside a (multi-line) item lead it
        return dataclasses.replace(
            item, comments=tuple(leading + [t for _, _, t in inner]), trailing_comment=trailing
        )
    brace_line, brace_end = brace
    before = [t for off, _, t in inner if off < brace_end]
    body = [c for c in inner if c[0] >= brace_end]
    head = tuple(leading + before)
    if isinstance(item, Input):
        lead, trail, opening, closing = _distribute(body, item.sets, brace_line)
        sets = tuple(
            dataclasses.replace(s, comments=tuple(lead[i]), trailing_comment=trail[i])
            for i, s in enumerate(item.sets)
        )
        closing += [trailing] if trailing else []
        return dataclasses.replace(
            item, sets=sets, comments=head, trailing_comment=opening, end_comments=tuple(closing)
        )
    block = item.terms if isinstance(item, Action) else item
    assert isinstance(block, OutputBlock)
    block, opening = _attach_block(block, body, brace_line, trailing)
    if isinstance(item, Action):
        return dataclasses.replace(item, terms=block, comments=head, trailing_comment=opening)
    return dataclasses.replace(block, comments=head, trailing_comment=opening)


def _attach_block(
    block: OutputBlock, body: list[Comment], brace_line: int, after_close: str | None
) -> tuple[OutputBlock, str | None]:
    entries: list[Any] = list(block.terms)
    if block.default is not None:
        entries.append(block.default)
        entries.sort(key=lambda e: e.span.start)
    lead, trail, opening, closing = _distribute(body, entries, brace_line)
    terms = []
    default_lead: tuple[str, ...] = ()
    default_trail = None
    for i, entry in enumerate(entries):
        if isinstance(entry, OutputTerm):
            terms.append(
                dataclasses.replace(entry, comments=tuple(lead[i]), trailing_comment=trail[i])
            )
        else:
            default_lead, default_trail = tuple(lead[i]), trail[i]
    closing += [after_close] if after_close else []
    return (
        dataclasses.replace(
            block,
            terms=tuple(terms),
            default_comments=default_lead,
            default_trailing_comment=default_trail,
            end_comments=tuple(closing),
        ),
        opening,
    )
