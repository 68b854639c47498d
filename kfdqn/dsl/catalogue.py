"""The table of every diagnostic code, read from where each is declared: the parser's
modules (syntax), the registered checks (`analysis`, `coverage`), the env checks
(`binding`) and the allow comments (`allow`). docs/language.md has a section per code;
tests/test_docs_language.py keeps the two in step.
"""

from __future__ import annotations

from kfdqn.dsl import allow, analysis, binding, builder, recovery, source  # noqa: F401 - they declare
from kfdqn.dsl.checks import emitted_codes
from kfdqn.dsl.codes import DECLARED, Code, Severity

assert set(emitted_codes()) <= set(DECLARED)  # a check emits only declared codes


def codes() -> list[Code]:
    """Every code, in order."""
    return [DECLARED[name] for name in sorted(DECLARED)]


CODES: dict[str, tuple[Severity, str]] = {c: (c.severity, c.title) for c in codes()}
"""code → (severity, one-line title)."""
