"""`kfdqn distill RUN`: the rules a trained agent teaches back, in the file's own words."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from kfdqn.config import MAX_SEED
from kfdqn.errors import UsageError


def _returns_line(report: dict[str, Any]) -> str:
    parts = []
    for key, label in (("distilled", "distilled rules alone"), ("agent", "agent"),
                       ("written", "rules as written"), ("exported", "rules as exported")):
        value = report["returns"].get(key)
        if value is not None:
            parts.append(f"{label} {value['mean']:.1f}")
    seeds = report["return_seeds"]
    return (f"greedy returns ({seeds['episodes']} episodes from seed {seeds['first']}): "
            + ", ".join(parts))


def _consequents_line(report: dict[str, Any]) -> list[str]:
    kept = report["consequents"]["kept"]
    if kept == "vocabulary":
        return []
    agreement = report["consequents"]["agreement"]
    return [f"your rules keep their consequents as {kept} (they choose the agent's action "
            f"in {100 * agreement[kept]:.1f} % of the states)"]


def _summary(report: dict[str, Any]) -> str:
    fidelity = report["fidelity"]
    rules = report["rules"]
    lines = [
        f"distilled {report['run_dir']} ({report['algo']} on {report['env_id']}) in "
        f"{report['seconds']:.1f} s: {rules['new']} new rule(s), {rules['total']} in all"
        + (f"; new inputs: {', '.join(report['new_inputs'])}" if report["new_inputs"] else ""),
        f"fidelity on {report['states']['heldout']:,} held-out states: "
        f"{100 * fidelity['distilled']:.1f} % (the file's rules alone "
        f"{100 * fidelity['file_rules']:.1f} %)",
        *_consequents_line(report),
        _returns_line(report),
    ]
    for flag in report["flagged"]:
        lines.append(f"flagged rule {flag['rule']}: the agent takes {flag['agent_action']} in "
                     f"{100 * flag['agent_share']:.0f} % of the states where it fires")
    return "\n".join(lines) + "\n"


def register(app: typer.Typer) -> None:
    @app.command("distill")
    def distill_command(
        run_dir: Annotated[Path, typer.Argument(help="A run directory written by `kfdqn train`.")],
        out: Annotated[Path | None, typer.Option(
            "--out", "-o", help="Write the distilled file here, atomically (default: stdout)."
        )] = None,
        in_place: Annotated[bool, typer.Option(
            "--in-place", help="Overwrite your rule file (the one the run started from, or "
            "--vocabulary); the old one goes to FILE.bak (never over an earlier backup).")
        ] = False,
        max_rules: Annotated[int, typer.Option(
            "--max-rules", "-k", min=1, help="The most new rules.")] = 16,
        states: Annotated[int, typer.Option(
            "--states", min=100, help="States gathered (replay buffer and greedy roll-outs) "
            "before the rules' own roll-outs add more.")] = 20_000,
        max_length: Annotated[int, typer.Option(
            "--max-length", min=1, max=3, help="The most conditions in a new rule.")] = 2,
        new_inputs: Annotated[bool, typer.Option(
            "--new-inputs", help="Also propose inputs over observation values the file does "
            "not read (sets at observed percentiles, marked suggested).")] = False,
        vocabulary: Annotated[Path | None, typer.Option(
            "--vocabulary", help="Distil into this file's inputs, sets and actions (for a run "
            "trained without rules, e.g. DQN; its rules may be empty).")] = None,
        episodes: Annotated[int, typer.Option(
            "--episodes", "-n", min=1, help="Greedy roll-outs per policy for the returns.")] = 10,
        seed: Annotated[int, typer.Option(
            "--seed", "-s", min=0, max=(MAX_SEED - 9_000_000) // 1000,
            help="Seed of the sampling and of every roll-out.")] = 0,
        as_json: Annotated[bool, typer.Option(
            "--json", help="Print the report as JSON on stdout (needs --out or --in-place).")
        ] = False,
        consequents: Annotated[str, typer.Option(
            "--consequents", help="Your rules keep their consequents as exported, as "
            "written, or (auto) whichever choose the agent's action in more states.")
        ] = "auto",
        allow_import: Annotated[bool, typer.Option(
            "--allow-import", help="Trust the run directory: let its config.toml name "
            "module:Class, whose code is then imported and run.")] = False,
    ) -> None:
        """Induce rules from a trained agent's greedy actions, in the vocabulary of the
        run's `.kfr` file: your rules stay (consequents as exported or as written,
        whichever agree more with the agent), rules the agent contradicts get a comment,
        new rules go into one marked block with their support and agreement. Prints
        fidelity on held-out states and the greedy returns of the distilled rules alone,
        the agent and your rules."""
        from kfdqn.cli.rule_output import rule_text_destination, stdout_exact
        from kfdqn.distill import DistillSettings, distill
        from kfdqn.export.files import write_atomic
        from kfdqn.rundir import LEARNED_NAME, RULES_NAME
        from kfdqn.rundir.knowledge import read_text_exact

        if out is not None and in_place:
            raise UsageError("--out and --in-place exclude each other", hint="pick one destination")
        if as_json and out is None and not in_place:
            raise UsageError("--json prints the report on stdout, where the file would go",
                             hint="write the file with --out FILE (or --in-place)")
        settings = DistillSettings(max_rules=max_rules, states=states, max_length=max_length,
                                   new_inputs=new_inputs, episodes=episodes, seed=seed,
                                   vocabulary=vocabulary, allow_import=allow_import,
                                   consequents=consequents)
        result = distill(run_dir, settings)

        # A vocabulary file is not the run's: no record of its text to check it against.
        expected = None if vocabulary is not None else [
            read_text_exact(path) for path in (Path(run_dir) / RULES_NAME,
                                               Path(run_dir) / LEARNED_NAME)
            if path.is_file()]
        destination = rule_text_destination(
            Path(run_dir), in_place=in_place, out=out, user_file=result.user_file,
            run_record=Path(run_dir) / RULES_NAME, expected_texts=expected,
            what="the distilled file")

        for note in result.notes:
            sys.stderr.write(f"note: lint: {note}\n")
        if destination is None:
            stdout_exact(result.text)
            sys.stderr.write(_summary(result.report))
            return
        saved = write_atomic(destination, result.text, backup=in_place)
        result.report["out"] = str(destination)
        result.report["backup"] = str(saved) if saved else None
        sys.stderr.write(_summary(result.report)
                         + (f"the previous file is in {saved}\n" if saved else ""))
        if as_json:
            typer.echo(json.dumps(result.report, indent=2))
        else:
            typer.echo(str(destination))
