"""`kfdqn fmt PATH... [--check]`: rewrite rule files in the canonical layout.

Comments and the order of items are kept; only layout changes (see
`kfdqn.dsl.printer`). The new text is written to a temporary file beside the original
and moved over it, so a file is never left half-written. A file with a syntax error is
left alone (its diagnostics are shown, exit 1). A symlink is written through; a
read-only file is left alone with a message (exit 2). With `--check` nothing is
written and the exit code is 1 when some file would change. Paths rewritten go to stdout.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from kfdqn.atomic import ReadOnlyFileError, atomic_write_text
from kfdqn.errors import UnreadableFileError


def fmt(
    paths: Annotated[
        list[Path], typer.Argument(help="The .kfr files to format.", metavar="PATH")
    ],
    check: Annotated[
        bool, typer.Option("--check", help="Change nothing; exit 1 if a file would change.")
    ] = False,
) -> None:
    """Rewrite .kfr files in the canonical layout, comments kept."""
    from kfdqn.dsl import read_source
    from kfdqn.dsl.diagnostics import render_text
    from kfdqn.dsl.formatting import format_text

    unreadable = failed = changed = unwritable = 0
    for path in paths:
        try:
            text, diagnostics = read_source(path)
        except UnreadableFileError as error:
            unreadable += 1
            sys.stderr.write(f"error: {error.message}\n")
            continue
        new = None
        if text is not None:
            new, diagnostics = format_text(text, str(path))
        if new is None:
            failed += 1
            sources = {str(path): text} if text is not None else {}
            sys.stderr.write(render_text(diagnostics, sources))
            sys.stderr.write(f"error: {path} was not formatted (it does not parse)\n")
            continue
        raw = path.read_bytes().decode("utf-8", errors="replace")
        if new == raw:
            continue
        changed += 1
        if check:
            sys.stderr.write(f"would reformat {path}\n")
        else:
            try:
                # Through a symlink, never over a read-only file (kfdqn.atomic).
                atomic_write_text(path, new)
            except (ReadOnlyFileError, OSError) as error:
                changed -= 1
                unwritable += 1
                message = (error.message if isinstance(error, ReadOnlyFileError)
                           else f"cannot write {path}: {error.strerror or error}")
                sys.stderr.write(f"error: {message}\n")
                continue
            sys.stdout.write(f"{path}\n")
    verb = "would reformat" if check else "reformatted"
    sys.stderr.write(f"{verb} {changed} of {len(paths)} file{'s' * (len(paths) != 1)}\n")
    if unreadable or unwritable:
        raise typer.Exit(2)
    if failed or (check and changed):
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    app.command("fmt")(fmt)
