"""A `.kfr` document as the language server keeps it: its text, tree and diagnostics,
re-analysed incrementally so a 10,000-rule file answers within a second of a change.

The diagnostics are exactly `kfdqn lint`'s (`kfdqn.dsl.parse`): the same codes, spans
and messages. What is incremental is only the syntax pass, which is most of the cost:

* the text is cut into *pages* at item boundaries (a line that starts with an item
  keyword, with the comments above it), page ends chosen by the content so an edit
  moves no boundary but its own;
* a page whose text did not change keeps its items from the last analysis; its spans
  are moved by the number of lines inserted or removed above it;
* a changed page is parsed alone, preceded by as many newlines as there are lines
  above it, so its spans are the file's own;
* the items are joined into one tree and the semantic checks run on the whole tree,
  as lint does.

An item that parses alone parses the same in place: items start in the grammar's start
state, and comments before an item belong to it. Any page with a syntax error falls back
to one parse of the whole text (lint reports several syntax errors, resuming after each),
and so does anything unusual (a byte-order mark). `tests/test_lsp.py` checks the
diagnostics against `kfdqn.dsl.parse` after random edits.
"""

from __future__ import annotations

import dataclasses
import re
import zlib
from dataclasses import dataclass

from kfdqn.dsl import ast
from kfdqn.dsl.diagnostics import Diagnostic

_ITEM_START = re.compile(
    r"(?:knowledge|option|input|action|output|rule|if)(?![A-Za-z0-9_])", re.IGNORECASE)
_COMMENT_OR_BLANK = re.compile(r"[ \t\f\r]*(?:#.*)?\Z")

PAGE_MASK = 0x1F
"""A page ends after an item whose first line hashes to 0 under this mask: about 32
items a page, wherever the edit."""


@dataclass
class _Page:
    text: str
    first_line: int
    """1-based line of the page's first line when its items were parsed."""
    lines: int
    items: tuple[ast.Item, ...]
    trailing: tuple[str, ...]


def split_pages(text: str) -> list[tuple[int, str]]:
    """(first line, text) of each page; the pages concatenate to `text`."""
    lines = text.split("\n")
    starts: list[int] = []  # 0-based line indexes where an item (with its comments) starts
    for i, line in enumerate(lines):
        if _ITEM_START.match(line):
            j = i
            # The comments (and blank lines) right above an item are the item's.
            while j > 0 and (not starts or j - 1 > starts[-1]) and \
                    _COMMENT_OR_BLANK.match(lines[j - 1]):
                j -= 1
            starts.append(j)
    if not starts or starts[0] != 0:
        starts.insert(0, 0)
    cuts = [0]
    for k in range(1, len(starts)):
        head = lines[starts[k - 1]:starts[k]]
        key = next((h for h in head if not _COMMENT_OR_BLANK.match(h)), "")
        if zlib.crc32(key.encode("utf-8", "surrogatepass")) & PAGE_MASK == 0:
            cuts.append(starts[k])
    pages = []
    for k, start in enumerate(cuts):
        stop = cuts[k + 1] if k + 1 < len(cuts) else len(lines)
        body = "\n".join(lines[start:stop])
        if stop < len(lines):
            body += "\n"
        pages.append((start + 1, body))
    return pages


# ---------------------------------------------------------------------------
# Spans of items parsed where they used to be


_FIELDS: dict[type, tuple[str, ...]] = {}
_LEAVES = (str, int, float, bool, type(None))


def walk_spans(node, out: list[ast.Span]) -> None:
    """Every span in `node` (a tree, an item, a tuple of them)."""
    if isinstance(node, _LEAVES):
        return
    if type(node) is ast.Span:  # before the tuples: a span is a named tuple
        out.append(node)
        return
    if isinstance(node, tuple):
        for n in node:
            walk_spans(n, out)
        return
    names = _FIELDS.get(type(node))
    if names is None:
        names = _FIELDS[type(node)] = tuple(f.name for f in dataclasses.fields(node))
    for name in names:
        walk_spans(getattr(node, name), out)


def moved(span: ast.Span, delta: int) -> ast.Span:
    if delta == 0 or span.line <= 0:
        return span
    return ast.Span(span.line + delta, span.column, span.end_line + delta, span.end_column,
                    span.start, span.end)


@dataclass
class Page:
    text: str
    parsed_line: int
    """The 1-based line the page started on when its items were parsed: their spans
    say where they were then."""
    lines: int
    items: tuple[ast.Item, ...]
    trailing: tuple[str, ...]
    first_line: int = 0
    """Where the page starts now."""
    offset0: int = 0
    """What the spans' character offsets count from at the page's start: the page's
    offset in the text it was parsed in (the whole text, or the padded page)."""
    _span_ids: frozenset[int] | None = None

    @property
    def delta(self) -> int:
        return self.first_line - self.parsed_line

    def span_ids(self) -> frozenset[int]:
        if self._span_ids is None:
            spans: list[ast.Span] = []
            walk_spans(self.items, spans)
            walk_spans(self.trailing, spans)
            self._span_ids = frozenset(id(s) for s in spans)
        return self._span_ids


SMALL = 1500
"""Up to this many lines a document is simply parsed whole at every change (a few
milliseconds); above it, by pages."""


# ---------------------------------------------------------------------------
# The document


class Document:
    """One open document. `update(text)` re-analyses it. `pages` hold the items of the
    last text that parsed (`parsed` says whether that is the current text), each with
    the line offset its spans need (`Page.delta`): use `moved(span, page.delta)`."""

    def __init__(self, uri: str, filename: str) -> None:
        self.uri = uri
        self.filename = filename
        self.text = ""
        self.version: int | None = None
        self.pages: list[Page] = []
        self.parsed = False
        self.diagnostics: list[Diagnostic] = []
        self.generation = 0
        """Bumped at every update that parsed (for caches of what the tree says)."""
        self.full_parses = 0
        """How many updates parsed the whole text (for tests and the benchmark)."""

    def items(self):
        """(item, line delta) of the last text that parsed, in order."""
        for page in self.pages:
            for item in page.items:
                yield item, page.delta

    def update(self, text: str, version: int | None = None) -> list[Diagnostic]:
        from kfdqn.dsl import apply_allowances
        from kfdqn.dsl.analysis import check

        self.text, self.version = text, version
        tree, diagnostics, pages = self._syntax(text)
        if tree is not None:
            diagnostics = diagnostics + self._remap(check(tree, self.filename), pages, tree)
        self.diagnostics = apply_allowances(diagnostics, text, self.filename)
        self.parsed = tree is not None
        if pages is not None:
            self.pages = pages
            self.generation += 1
        return self.diagnostics

    # -- syntax ----------------------------------------------------------------

    def _full(self, text: str):
        from kfdqn.dsl.parser import parse_syntax

        self.full_parses += 1
        tree, diagnostics = parse_syntax(text, self.filename)
        if tree is None:
            return None, diagnostics, None
        return tree, diagnostics, self._paged(text, tree)

    def _paged(self, text: str, tree: ast.KnowledgeFile) -> list[Page]:
        """The pages of a whole-text tree (for the next update to reuse)."""
        if text.count("\n") < SMALL:
            return [Page(text, 1, text.count("\n"), tree.items, tree.trailing_comments, 1, 0)]
        split = split_pages(text)
        bounds = [first for first, _ in split] + [1 << 62]
        buckets: list[list[ast.Item]] = [[] for _ in split]
        k = 0
        for item in tree.items:
            while item.span.line >= bounds[k + 1]:
                k += 1
            buckets[k].append(item)
        last = len(split) - 1
        pages, offset = [], 0
        for p, (first, body) in enumerate(split):
            pages.append(Page(body, first, body.count("\n"), tuple(buckets[p]),
                              tree.trailing_comments if p == last else (), first, offset))
            offset += len(body)
        return pages

    def _syntax(self, text: str):
        from kfdqn.dsl.parser import parse_syntax

        # The pages of the last text that parsed stay a good cache while the current
        # text has a syntax error: fixing it re-parses only what changed.
        if len(self.pages) <= 1 or text.startswith("\ufeff") or text.count("\n") < SMALL:
            return self._full(text)
        old: dict[str, Page] = {p.text: p for p in self.pages}
        pages: list[Page] = []
        split = split_pages(text)
        for p, (first, body) in enumerate(split):
            last = p == len(split) - 1
            page = old.pop(body, None)  # each old page's items serve one new page only:
            # two pages of the same text need their own spans, to be told apart
            if page is not None and page.trailing and not last:
                page = None  # comments that ended the file now precede an item
            if page is None:
                tree, diagnostics = parse_syntax("\n" * (first - 1) + body, self.filename)
                if tree is None or diagnostics or (tree.trailing_comments and not last):
                    return self._full(text)
                page = Page(body, first, body.count("\n"), tree.items, tree.trailing_comments,
                            offset0=first - 1)
            else:
                page = Page(page.text, page.parsed_line, page.lines, page.items,
                            page.trailing if last else (), offset0=page.offset0,
                            _span_ids=page._span_ids)
            page.first_line = first
            pages.append(page)
        items = tuple(item for page in pages for item in page.items)
        end_line = text.count("\n") + 1
        end_column = len(text) - (text.rfind("\n") + 1) + 1
        # The whole file's span, as the parser gives it (KFR120 points at its end).
        span = ast.Span(1, 1, end_line, end_column, 0, len(text))
        return ast.KnowledgeFile(items, pages[-1].trailing, span), [], pages

    # -- diagnostics of a tree whose spans are partly out of date --------------

    def _remap(self, diagnostics: list[Diagnostic], pages: list[Page] | None,
               tree: ast.KnowledgeFile) -> list[Diagnostic]:
        shifted = [p for p in pages or () if p.delta]
        if not shifted:
            return diagnostics
        delta_of: dict[int, int] = {}
        for page in shifted:
            d = page.delta
            for sid in page.span_ids():
                delta_of[sid] = d

        unmoved: set[int] | None = None

        def fix(span: ast.Span) -> ast.Span:
            nonlocal unmoved
            if span is tree.span:
                return span
            d = delta_of.get(id(span))
            if d is None:
                if unmoved is None:
                    unmoved = set().union(*(p.span_ids() for p in pages or () if not p.delta))
                # A span of no page at all was made by the checks from others.
                d = 0 if id(span) in unmoved else _delta_by_place(span, pages or [])
            return moved(span, d)

        out = []
        for diag in diagnostics:
            notes = tuple(dataclasses.replace(n, span=fix(n.span)) for n in diag.notes)
            out.append(dataclasses.replace(diag, span=fix(diag.span), notes=notes))
        return out


def _delta_by_place(span: ast.Span, pages: list[Page]) -> int:
    """The delta of a span the checks made from two others (`lo .. hi` of an input):
    the page holding a span that starts where it starts (line, column and offset)."""
    for page in pages:
        if not page.parsed_line <= span.line <= page.parsed_line + page.lines:
            continue
        spans: list[ast.Span] = []
        walk_spans(page.items, spans)
        if any((s.line, s.column, s.start) == (span.line, span.column, span.start)
               for s in spans):
            return page.delta
    return 0
