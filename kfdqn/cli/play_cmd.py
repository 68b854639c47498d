"""`kfdqn play`: the knowledge alone, acting greedily — the bar every learner must beat."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

from kfdqn.config import MAX_SEED


def _format_summary(summary: dict, header: str) -> str:
    lines = [header]
    for key in ("return", "length"):
        s = summary[key]
        lines.append(
            f"  {key:<8} mean {s['mean']:.2f}  median {s['median']:g}  min {s['min']:g}  "
            f"max {s['max']:g}  (std {s['std']:.2f})"
        )
    rate = summary["success_rate"]
    lines.append(
        "  success  n/a (the env defines no success)" if rate is None
        else f"  success  {rate:.2%} of episodes"
    )
    return "\n".join(lines) + "\n"


def register(app: typer.Typer) -> None:
    @app.command("play")
    def play_command(
        rules: Annotated[Path, typer.Option("--rules", "-r", help="The .kfr rule file.")],
        env: Annotated[str | None, typer.Option(
            "--env", "-e", help="Env id (default: the file's `for ENV_ID`).")] = None,
        episodes: Annotated[int, typer.Option(
            "--episodes", "-n", min=1, help="Episodes to play.")] = 10,
        seed: Annotated[int, typer.Option(
            "--seed", "-s", min=0, max=MAX_SEED, help="Episode i resets with seed+i.")] = 0,
        render: Annotated[bool, typer.Option(
            "--render", help="Show the env in a window.")] = False,
        as_json: Annotated[bool, typer.Option(
            "--json", help="Print JSON (summary + episodes).")] = False,
        allow_import: Annotated[bool, typer.Option(
            "--allow-import", help="Trust the rule file: let its header name module:Class, "
            "whose code is then imported and run.")] = False,
    ) -> None:
        """Play the knowledge alone (greedy, no learning): the bar every learner must beat.

        Reports mean, median, min and max return and episode length, and the success
        rate where the env defines one, as train, eval and bench count it
        (MountainCar: reaching the flag; CartPole-v0: the full 200 steps; robot envs:
        info["success"]). Episode i resets with seed SEED+i.
        """
        import torch
        from rich.progress import Progress

        from kfdqn.fuzzy.loading import load_knowledge
        from kfdqn.fuzzy.play import play_episodes, summarize

        torch.set_num_threads(1)
        loaded = load_knowledge(rules, env, env_required=True, allow_import=allow_import)
        assert loaded.env_id is not None
        with Progress(transient=True, console=_stderr_console()) as progress:
            task = progress.add_task("playing", total=episodes)
            results = play_episodes(
                loaded.knowledge, loaded.env_id, episodes, seed,
                render_mode="human" if render else None,
                on_episode=lambda _r: progress.advance(task),
            )
        summary = summarize(results)
        if as_json:
            payload = {
                "rules": str(rules), "knowledge": loaded.knowledge.spec.name,
                "env": loaded.env_id, "seed": seed, "summary": summary, "episodes": results,
            }
            typer.echo(json.dumps(payload, indent=2))
            return
        header = (
            f"knowledge {loaded.knowledge.spec.name} on {loaded.env_id}: {episodes} "
            f"episode(s), seeds {seed}..{seed + episodes - 1}"
        )
        sys.stdout.write(_format_summary(summary, header))


def _stderr_console():
    from rich.console import Console

    return Console(stderr=True)
