"""Diagnostic codes: each declared once, by the module whose code emits it.

A code is a string (`"KFR101"`, so it compares, sorts and serialises as one) that also
carries its severity and a one-line title. The parser's modules declare the syntax
codes, the checks declare theirs as they register (`checks.register`), and the table
of every code (`catalogue.CODES`, which docs/language.md follows) is read from these
declarations. Codes are never reused for a different meaning.
"""

from __future__ import annotations

from typing import Literal

Severity = Literal["error", "warning"]


class Code(str):
    """A diagnostic code with its severity and title."""

    severity: Severity
    title: str

    def __new__(cls, code: str, severity: Severity, title: str) -> Code:
        self = super().__new__(cls, code)
        self.severity = severity
        self.title = title
        return self


DECLARED: dict[str, Code] = {}
"""Every code declared so far, by name."""


def declare(code: str, severity: Severity, title: str) -> Code:
    """Declare a code (once: a second declaration of the same code is a bug)."""
    if code in DECLARED:
        raise ValueError(f"diagnostic code {code} is declared twice")
    DECLARED[code] = declared = Code(code, severity, title)
    return declared


def severity_of(code: str) -> Severity:
    return DECLARED[code].severity
