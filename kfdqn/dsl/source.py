"""Source text: decoding a file's bytes, and turning offsets into spans and lines.

A `.kfr` file is UTF-8. A leading byte-order mark is dropped and CRLF line ends are
accepted (spans are counted in the decoded text without the BOM, as `Span` says).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

from kfdqn.dsl.ast import Span
from kfdqn.dsl.codes import declare

BOM = "\ufeff"

KFR005 = declare("KFR005", "error", "the file is not UTF-8 text")
"""Bytes that `decode` cannot read (reported by `kfdqn.dsl.read_source`)."""


class DecodeFailure(Exception):
    """The bytes are not UTF-8; `offset` is the byte offset of the first bad byte and
    `line`/`column` where it sits."""

    def __init__(self, offset: int, line: int, column: int) -> None:
        super().__init__(f"not UTF-8 at byte {offset}")
        self.offset = offset
        self.line = line
        self.column = column


def decode(data: bytes) -> str:
    """Bytes → text without a BOM. Raises DecodeFailure (with its position) when the
    bytes are not UTF-8."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        good = data[: error.start].decode("utf-8", errors="replace")
        if good.startswith(BOM):
            good = good[1:]
        line = good.count("\n") + 1
        column = len(good) - (good.rfind("\n") + 1) + 1
        raise DecodeFailure(error.start, line, column) from None
    return strip_bom(text)


def strip_bom(text: str) -> str:
    return text[1:] if text.startswith(BOM) else text


@dataclass
class LineIndex:
    """Offsets of line starts, for offset → (line, column) and line → text."""

    text: str
    starts: list[int]

    @classmethod
    def of(cls, text: str) -> LineIndex:
        starts = [0]
        find = text.find
        pos = find("\n")
        while pos >= 0:
            starts.append(pos + 1)
            pos = find("\n", pos + 1)
        return cls(text, starts)

    def position(self, offset: int) -> tuple[int, int]:
        """1-based (line, column) of a 0-based offset."""
        offset = max(0, min(offset, len(self.text)))
        line = bisect.bisect_right(self.starts, offset)
        return line, offset - self.starts[line - 1] + 1

    def span(self, start: int, end: int) -> Span:
        line, column = self.position(start)
        end_line, end_column = self.position(end)
        return Span(line, column, end_line, end_column, start, end)

    def line_text(self, line: int) -> str:
        """The text of a 1-based line without its line end ('' past the end)."""
        if line < 1 or line > len(self.starts):
            return ""
        start = self.starts[line - 1]
        end = self.starts[line] - 1 if line < len(self.starts) else len(self.text)
        return self.text[start:end].rstrip("\r\n")

    def end_span(self) -> Span:
        """A zero-width span at the end of the text (where an unexpected end points)."""
        end = len(self.text)
        # Point at the last character that is not a line end, so the caret sits on a
        # visible line rather than on an empty one after the final newline.
        stripped = self.text.rstrip()
        if stripped:
            end = len(stripped)
        return self.span(end, end)
