"""Switching warnings off with a comment: `# kfr: allow KFR207 KFR208`.

On a line of its own the comment allows those warnings in the whole file; at the end
of a line that holds code it allows them on that line only (the line a diagnostic
starts on). Errors cannot be switched off. A code that no diagnostic has is KFR210
(known codes: those declared, which `kfdqn.dsl.parse` has all imported).
"""

from __future__ import annotations

import re

from kfdqn.dsl.ast import Span
from kfdqn.dsl.codes import DECLARED, declare
from kfdqn.dsl.diagnostics import Diagnostic, sort_key

KFR210 = declare("KFR210", "warning", "an allow comment names an unknown code")

_ALLOW_RE = re.compile(r"#\s*kfr:\s*allow\b([^\r\n]*)", re.IGNORECASE)
_CODE_RE = re.compile(r"KFR\d{3}", re.IGNORECASE)


class Allowances:
    """The allow comments of one text: codes allowed file-wide, codes allowed per
    line, and the unknown codes named (as KFR210 diagnostics)."""

    def __init__(self, text: str, filename: str) -> None:
        self.file_wide: set[str] = set()
        self.by_line: dict[int, set[str]] = {}
        self.unknown: list[Diagnostic] = []
        if "kfr:" not in text.lower():
            return
        line, seen = 1, 0
        for m in _ALLOW_RE.finditer(text):
            line += text.count("\n", seen, m.start())
            seen = m.start()
            line_start = text.rfind("\n", 0, m.start()) + 1
            on_code_line = text[line_start : m.start()].strip() != ""
            allowed = self.by_line.setdefault(line, set()) if on_code_line else self.file_wide
            for word in _CODE_RE.finditer(m.group(1)):
                code = word.group().upper()
                if code in DECLARED:
                    allowed.add(code)
                    continue
                start = m.start(1) + word.start()
                column = start - line_start + 1
                span = Span(line, column, line, column + len(code), start, start + len(code))
                self.unknown.append(
                    Diagnostic.make(
                        KFR210,
                        f"'{word.group()}' is no diagnostic code",
                        span,
                        filename,
                        "name codes like KFR207 (see `docs/language.md`, Diagnostics)",
                    )
                )

    def allows(self, d: Diagnostic) -> bool:
        if d.is_error:
            return False
        return d.code in self.file_wide or d.code in self.by_line.get(d.span.line, ())


def allowed_warnings(text: str) -> set[str]:
    """Warning codes a file switches off for the whole file."""
    return Allowances(text, "<string>").file_wide


def apply_allowances(
    diagnostics: list[Diagnostic], text: str, filename: str | None = None
) -> list[Diagnostic]:
    """The diagnostics without the warnings `text` switches off, plus KFR210 for codes
    an allow comment names that do not exist, in report order."""
    name = filename or (diagnostics[0].filename if diagnostics else "<string>")
    allow = Allowances(text, name)
    kept = [d for d in diagnostics + allow.unknown if not allow.allows(d)]
    return sorted(kept, key=sort_key)
