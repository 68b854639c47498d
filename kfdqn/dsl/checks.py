"""The registry of semantic checks: one function per check, each declaring the codes
it emits.

A check is a function of a `Context` (the tree, the file name, what earlier checks
found) registered with `@register(CODE, ...)`, where each CODE is declared by
`codes.declare` (code, severity, one-line title). `run_checks` runs them in
registration order, in three stages: the `tree` checks always; the `advice` checks
(conflicts, favoured actions), then the `coverage` checks (which reuse the condition
keys the advice computed), only on a tree without errors, since they read its numbers.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

from kfdqn.dsl.ast import Action, Input, KnowledgeFile, Span
from kfdqn.dsl.codes import Code
from kfdqn.dsl.diagnostics import Diagnostic, Note

Stage = Literal["tree", "advice", "coverage"]


@dataclass
class Context:
    """What a check reads and writes: the tree, its diagnostics so far, and what the
    declaration checks found (the first declaration of each input and action, by
    name), for the reference checks after them."""

    tree: KnowledgeFile
    filename: str
    out: list[Diagnostic] = field(default_factory=list)
    inputs: dict[str, Input] = field(default_factory=dict)
    actions: dict[str, Action] = field(default_factory=dict)
    keys: list[object] | None = None
    """condition_key per rule, once a check has computed them."""

    def add(
        self,
        code: Code,
        message: str,
        span: Span,
        help: str | None = None,
        notes: Sequence[Note] = (),
    ) -> None:
        self.out.append(Diagnostic.make(code, message, span, self.filename, help, notes))


@dataclass(frozen=True)
class Check:
    run: Callable[[Context], None]
    codes: tuple[Code, ...]
    stage: Stage


CHECKS: list[Check] = []
"""Every registered check, in the order they run."""


def register(*codes: Code, stage: Stage = "tree") -> Callable:
    """Register the decorated function as a check that emits `codes`."""

    def add(run: Callable[[Context], None]) -> Callable[[Context], None]:
        CHECKS.append(Check(run, codes, stage))
        return run

    return add


def run_checks(tree: KnowledgeFile, filename: str) -> list[Diagnostic]:
    """The diagnostics of every registered check on `tree`."""
    ctx = Context(tree, filename)
    for stage in ("tree", "advice", "coverage"):
        if stage != "tree" and any(d.is_error for d in ctx.out):
            break
        for check in CHECKS:
            if check.stage == stage:
                check.run(ctx)
    return ctx.out


def emitted_codes() -> list[Code]:
    """The codes the registered checks declare."""
    return [code for check in CHECKS for code in check.codes]
