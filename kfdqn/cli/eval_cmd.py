"""`kfdqn eval`: greedy test episodes of a trained run."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from kfdqn.config import MAX_SEED


def register(app: typer.Typer) -> None:
    @app.command("eval")
    def eval_command(
        run_dir: Annotated[Path, typer.Argument(help="A run directory written by `kfdqn train`.")],
        episodes: Annotated[int | None, typer.Option(
            "--episodes", "-n", help="Test episodes (default: the config's, 100).")] = None,
        seed: Annotated[int | None, typer.Option(
            "--seed", "-s", min=0, max=MAX_SEED,
            help="Test seed (default 1, as the paper; never a training "
                                 "reset seed).")] = None,
        policy: Annotated[str, typer.Option(
            "--policy", help="agent (the trained agent's greedy rule), q (argmax Q), "
                             "knowledge (the learned rules alone) or rules (the rules "
                             "as written).")] = "agent",
        as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
        allow_import: Annotated[bool, typer.Option(
            "--allow-import", help="Trust the run directory: let its config.toml name "
            "module:Class, whose code is then imported and run.")] = False,
    ) -> None:
        """Run greedy test episodes and print success rate and return statistics."""
        from kfdqn.training.evaluate import evaluate

        result = evaluate(run_dir, episodes, seed, policy, allow_import=allow_import)
        if as_json:
            typer.echo(json.dumps(result, indent=2))
            return
        line = (f"{result['algo']} on {result['env_id']} ({result['policy']} policy), "
                f"{result['episodes']} episodes from seed {result['seed']}: "
                f"mean return {result['mean_return']:.2f} ± {result['std_return']:.2f} "
                f"(min {result['min_return']:.1f}, max {result['max_return']:.1f})")
        if result["success_rate"] is not None:
            line += f", success {100 * result['success_rate']:.1f} %"
        typer.echo(line)
