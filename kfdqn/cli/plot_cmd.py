"""`kfdqn plot`: the membership functions of a rule file, or its decision surface."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    @app.command("plot")
    def plot_command(
        path: Annotated[Path, typer.Argument(help="The .kfr rule file.")],
        input_name: Annotated[str | None, typer.Option(
            "--input", "-i", help="Only this input.")] = None,
        out: Annotated[Path | None, typer.Option(
            "--out", "-o", help="Write a PNG here instead.")] = None,
        surface: Annotated[tuple[str, str] | None, typer.Option(
            "--surface", metavar="X Y",
            help="Draw the preferred action (and its margin) over inputs X and Y.")] = None,
        at: Annotated[list[str] | None, typer.Option(
            "--at", metavar="NAME=VALUE",
            help="With --surface: hold another input at VALUE (default: its universe's "
            "middle). Repeatable.")] = None,
    ) -> None:
        """Plot a rule file's membership functions, or its decision surface.

        Every input's sets over its universe, in the terminal (or a PNG with --out).
        --surface X Y draws the preferred action and its margin over two inputs.
        """
        from kfdqn.dsl import load_file
        from kfdqn.errors import UsageError
        from kfdqn.fuzzy import plot

        tree = load_file(path)
        if out is not None and out.suffix.lower() != ".png":
            raise UsageError(f"--out {out}: only PNG is written", hint="name it FILE.png")
        at = at or []
        if surface is None or surface[0] is None:
            if at:
                raise UsageError("--at only applies to --surface X Y")
            if out is None:
                sys.stdout.write(plot.render_memberships(tree, input_name))
            else:
                typer.echo(str(plot.save_memberships_png(tree, out, input_name)))
            return
        if input_name is not None:
            raise UsageError("--input and --surface do not go together")
        x_name, y_name = surface

        from kfdqn.fuzzy import compile_knowledge

        held = plot.parse_at(tree, at)
        knowledge = compile_knowledge(tree)
        resolution = (48, 20) if out is None else (200, 200)
        result = plot.decision_surface(tree, knowledge, x_name, y_name, held, resolution)
        if out is None:
            sys.stdout.write(plot.render_surface(result))
        else:
            typer.echo(str(plot.save_surface_png(result, out)))
