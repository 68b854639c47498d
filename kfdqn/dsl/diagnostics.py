"""Diagnostics as values, and their renderers (plain text with carets, and JSON).

A diagnostic carries a stable code (`KFR101`, declared in codes.py), a severity, the
smallest span that shows the problem, a message, an optional help line ("did you mean
…") and notes that point at related places (the first declaration of a duplicate name).
Rendering is separate, so the CLI, tests and other tools can show the same values their
own way.
"""

from __future__ import annotations

import difflib
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from kfdqn.dsl.ast import NO_SPAN, Span
from kfdqn.dsl.codes import Severity, severity_of
from kfdqn.dsl.source import LineIndex


@dataclass(frozen=True)
class Note:
    """A related place, e.g. the first declaration of a name declared twice."""

    message: str
    span: Span = NO_SPAN


@dataclass(frozen=True)
class Diagnostic:
    code: str
    message: str
    span: Span
    filename: str = "<string>"
    help: str | None = None
    notes: tuple[Note, ...] = ()
    severity: Severity = field(default="error")

    @classmethod
    def make(
        cls,
        code: str,
        message: str,
        span: Span,
        filename: str,
        help: str | None = None,
        notes: Sequence[Note] = (),
    ) -> Diagnostic:
        """A diagnostic whose severity is the code's (as declared, see codes.py)."""
        return cls(str(code), message, span, filename, help, tuple(notes), severity_of(code))

    @property
    def is_error(self) -> bool:
        return self.severity == "error"

    def to_json(self) -> dict:
        return {
            "file": self.filename,
            "line": self.span.line,
            "column": self.span.column,
            "end_line": self.span.end_line,
            "end_column": self.span.end_column,
            "severity": self.severity,
            "code": self.code,
            "message": self.message,
            "help": self.help,
            "notes": [
                {"message": n.message, "line": n.span.line, "column": n.span.column}
                for n in self.notes
            ],
        }


def sort_key(d: Diagnostic) -> tuple:
    return (d.filename, d.span.line, d.span.column, d.code, d.message)


def has_errors(diagnostics: Iterable[Diagnostic]) -> bool:
    return any(d.is_error for d in diagnostics)


def did_you_mean(name: str, candidates: Iterable[str]) -> str | None:
    """A "did you mean …" help line naming the closest candidates, or a list of what
    exists when nothing is close."""
    pool = sorted(set(candidates))
    if not pool:
        return None
    lowered = {c.lower(): c for c in pool}
    close = difflib.get_close_matches(name.lower(), list(lowered), n=3, cutoff=0.6)
    if close:
        return "did you mean " + " or ".join(f"'{lowered[c]}'" for c in close) + "?"
    shown = ", ".join(f"'{c}'" for c in pool[:8]) + (", …" if len(pool) > 8 else "")
    return f"declared: {shown}"


# ---------------------------------------------------------------------------
# Rendering

_MAX_SHOWN_LINE = 200  # a 10 MB line is shown as a window around the caret


def _source_excerpt(index: LineIndex, span: Span) -> list[str]:
    if span.line <= 0:
        return []
    line = index.line_text(span.line).replace("\t", " ")
    column = max(1, span.column)
    if span.end_line == span.line:
        width = max(1, span.end_column - span.column)
    else:
        width = max(1, len(line) - column + 1)
    offset = 0
    if len(line) > _MAX_SHOWN_LINE:
        offset = max(0, column - 1 - _MAX_SHOWN_LINE // 2)
        line = line[offset : offset + _MAX_SHOWN_LINE]
        width = min(width, _MAX_SHOWN_LINE)
    gutter = f"{span.line:>4} | "
    caret_pad = " " * (len(gutter) - 2) + "| " + " " * (column - 1 - offset)
    return [gutter + line, caret_pad + "^" * width]


def render_text(diagnostics: Sequence[Diagnostic], sources: dict[str, str] | None = None) -> str:
    """Plain text, one block per diagnostic:

    rules/x.kfr:12:8: error[KFR102]: input 'pole_angle' has no set 'lft'
      12 | IF pole_angle IS lft THEN move_left IS large
         |                  ^^^
      = help: did you mean 'left'?
    """
    sources = sources or {}
    indexes: dict[str, LineIndex] = {}
    out: list[str] = []
    for d in diagnostics:
        where = f"{d.filename}:{d.span.line}:{d.span.column}" if d.span.line else d.filename
        out.append(f"{where}: {d.severity}[{d.code}]: {d.message}")
        text = sources.get(d.filename)
        if text is not None:
            if d.filename not in indexes:
                indexes[d.filename] = LineIndex.of(text)
            out.extend(_source_excerpt(indexes[d.filename], d.span))
        for note in d.notes:
            at = f" (line {note.span.line}, column {note.span.column})" if note.span.line else ""
            out.append(f"     = note: {note.message}{at}")
        if d.help:
            out.append(f"     = help: {d.help}")
        out.append("")
    return "\n".join(out)


def render_json(diagnostics: Sequence[Diagnostic]) -> str:
    return json.dumps([d.to_json() for d in diagnostics], indent=2)


def summary(diagnostics: Sequence[Diagnostic]) -> str:
    errors = sum(1 for d in diagnostics if d.is_error)
    warnings = len(diagnostics) - errors
    return f"{errors} error{'s' * (errors != 1)}, {warnings} warning{'s' * (warnings != 1)}"
