"""`kfdqn diff A.kfr B.kfr`: what B's knowledge says differently from A's."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from kfdqn.errors import UsageError

FORMATS = ("text", "json")


def register(app: typer.Typer) -> None:
    @app.command("diff")
    def diff_command(
        a: Annotated[Path, typer.Argument(
            help="The first .kfr file (e.g. the rules you wrote).")],
        b: Annotated[Path, typer.Argument(help="The second .kfr file (e.g. an export).")],
        format: Annotated[str, typer.Option("--format", "-f", help="text or json.")] = "text",
    ) -> None:
        """A semantic diff: per rule (matched by name, else by position), the actions
        whose scores moved and by how much, preferred actions that flipped, terms that
        changed; membership sets that moved; rules added or removed."""
        from kfdqn.dsl import load_file
        from kfdqn.export.diff import diff_trees, render_json, render_text

        if format not in FORMATS:
            raise UsageError(f"unknown format {format!r}", hint="use --format text or json")
        tree_a, tree_b = load_file(a), load_file(b)
        diff = diff_trees(tree_a, tree_b, str(a), str(b))
        sys.stdout.write(render_json(diff) if format == "json" else render_text(diff))
