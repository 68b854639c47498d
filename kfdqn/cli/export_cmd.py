"""`kfdqn export RUN_DIR`: the run's learned knowledge, written into the original file."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from kfdqn.errors import UsageError


def register(app: typer.Typer) -> None:
    @app.command("export")
    def export_command(
        run_dir: Annotated[Path, typer.Argument(help="A kfdqn run directory.")],
        checkpoint: Annotated[Path | None, typer.Option(
            "--checkpoint", "-c",
            help="A checkpoint file (default: the run's checkpoints/last.pt, also mid-run)."
        )] = None,
        out: Annotated[Path | None, typer.Option(
            "--out", "-o", help="Write the exported file here (default: stdout).")] = None,
        in_place: Annotated[bool, typer.Option(
            "--in-place",
            help="Overwrite the rule file the run started from (backup in FILE.bak).")] = False,
        diff: Annotated[bool, typer.Option(
            "--diff", help="Also print what changed (on stderr).")] = False,
        onnx: Annotated[Path | None, typer.Option(
            "--onnx", help="Instead, write the greedy agent (rules + Q, the hybrid action) as "
            "one ONNX graph: obs float32 [B, D] -> action int64 [B] (needs kfdqn[deploy]).")
        ] = None,
        policy: Annotated[str, typer.Option(
            "--policy", help="With --onnx: agent (default), q or knowledge.")] = "agent",
        to: Annotated[str, typer.Option(
            "--to", help="kfr, or a model format: fll (FuzzyLite), fis (MATLAB), fcl (IEC "
                         "61131-7); exact or refused, see `kfdqn convert`.")] = "kfr",
    ) -> None:
        """Write the guiding knowledge's learned values into the run's own rule text:
        each learned consequent as `ACTION IS NEAREST_TERM @ VALUE`, learned membership
        sets marked `learned`; comments and layout kept. The result must lint clean and
        read back to the learned values, or nothing is written."""
        from kfdqn.cli.rule_output import rule_text_destination, stdout_exact
        from kfdqn.export import export_text
        from kfdqn.export.diff import diff_trees, render_text
        from kfdqn.export.files import write_atomic
        from kfdqn.rundir import LEARNED_NAME
        from kfdqn.rundir.knowledge import load_run_knowledge, read_text_exact

        if onnx is not None:
            _export_onnx(run_dir, onnx, policy, checkpoint, out, in_place, diff)
            return
        if policy != "agent":
            raise UsageError("--policy chooses what --onnx exports", hint="add --onnx FILE")
        if to not in ("kfr", "fll", "fis", "fcl"):
            raise UsageError(f"--to {to}: unknown format", hint="kfr, fll, fis or fcl")
        if to != "kfr" and in_place:
            raise UsageError("--in-place writes the rule file itself (.kfr)",
                             hint=f"write the {to} model with --out FILE.{to}")
        if out is not None and in_place:
            raise UsageError("--out and --in-place exclude each other",
                             hint="pick one destination")
        run = load_run_knowledge(run_dir, checkpoint)
        result = export_text(run.rules_text, run.knowledge, str(run.rules_path))
        if to != "kfr":
            # The learned rules as a model: each learned score its own constant term.
            from kfdqn.interop import system_of_tree, write_model

            system = system_of_tree(result.tree, str(run.rules_path))
            result.text = write_model(system, to)
            for note in system.notes:
                sys.stderr.write(f"note: {note}\n")

        learned_file = run_dir / LEARNED_NAME
        earlier = read_text_exact(learned_file) if learned_file.is_file() else None
        # The file as the run started from it, or as the run last exported it.
        expected = [run.rules_text] + ([earlier] if earlier is not None else [])
        destination = rule_text_destination(
            run_dir, in_place=in_place, out=out, user_file=run.source_path,
            run_record=run.rules_path, expected_texts=expected, what="the export")

        for note in result.notes:
            sys.stderr.write(f"note: {note}\n")
        if diff:
            sys.stderr.write(render_text(diff_trees(result.source_tree, result.tree,
                                                    str(run.rules_path), "exported")))
        where = (f"the checkpoint after {run.episode} episodes" if run.episode is not None
                 else str(run.checkpoint))
        counts = (f"{result.changed_consequents} consequent(s) changed, "
                  f"{result.added_consequents} added, {result.changed_sets} set(s) moved"
                  + (f", {result.declared_actions} action(s) declared"
                     if result.declared_actions else ""))
        if destination is None:
            stdout_exact(result.text)
            sys.stderr.write(f"exported {where}: {counts}\n")
            return
        saved = write_atomic(destination, result.text, backup=in_place)
        sys.stderr.write(f"exported {where}: {counts}"
                         + (f"; the previous file is in {saved}" if saved else "") + "\n")
        typer.echo(str(destination))


def _export_onnx(run_dir: Path, path: Path, policy: str, checkpoint: Path | None,
                 out: Path | None, in_place: bool, diff: bool) -> None:
    """`--onnx`: the run's last checkpoint as an ONNX policy (kfdqn.deploy.onnx)."""
    from kfdqn.api import load

    if checkpoint is not None or out is not None or in_place or diff:
        raise UsageError("--onnx exports the run's last checkpoint on its own",
                         hint="drop --checkpoint/--out/--in-place/--diff, or run them separately")
    result = load(run_dir).export_onnx(path, policy)
    checked = (f"same actions as torch on {result.checked:,} random observations"
               if result.checked is not None
               else "not run (onnxruntime is not installed)")
    sys.stderr.write(f"exported the {result.policy} policy of {run_dir} as ONNX "
                     f"({result.size:,} bytes); check: {checked}\n")
    typer.echo(str(path))
