"""The canonical layout of a rule file as text: what `kfdqn fmt` writes and the
language server's formatting offers (one function, so the two never differ)."""

from __future__ import annotations

from kfdqn.dsl.diagnostics import Diagnostic
from kfdqn.dsl.parser import parse_syntax
from kfdqn.dsl.printer import dumps
from kfdqn.errors import KfdqnError


def format_text(text: str, filename: str) -> tuple[str | None, list[Diagnostic]]:
    """(new text, diagnostics): new text is None when the file does not parse."""
    tree, diagnostics = parse_syntax(text, filename)
    if tree is None:
        return None, diagnostics
    new = dumps(tree)
    again, _ = parse_syntax(new, filename)
    if again != tree:  # a printer bug must never change what a file means
        raise KfdqnError(
            f"{filename}: formatting would change the file's meaning; left unchanged",
            "please report this as a bug, with the file",
        )
    return new, []
