"""`kfdqn envs`: list the envs `--env` accepts by name."""

from __future__ import annotations

import json

import typer


def register(app: typer.Typer) -> None:
    @app.command("envs")
    def envs_command(
        gymnasium_ids: bool = typer.Option(
            False, "--gymnasium", "-g", help="Also list every id in Gymnasium's registry."
        ),
        as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
    ) -> None:
        """List the project's envs (robot-goal, robot-obstacle) and, with --gymnasium,
        Gymnasium's. Any of them, or module:Class for your own env, works with --env."""
        from kfdqn.envs.lookup import known_env_ids
        from kfdqn.envs.registry import PROJECT_ENVS

        project = [
            {
                "id": spec.id,
                "description": spec.description,
                "observation": spec.observation,
                "actions": list(spec.actions),
                "entry_point": spec.entry_point,
                "kwargs": dict(spec.kwargs),
            }
            for spec in PROJECT_ENVS.values()
        ]
        others = [i for i in known_env_ids() if i not in PROJECT_ENVS] if gymnasium_ids else []
        if as_json:
            payload: dict = {"project": project}
            if gymnasium_ids:
                payload["gymnasium"] = others
            typer.echo(json.dumps(payload, indent=2))
            return
        width = max(len(p["id"]) for p in project)
        for entry in project:
            typer.echo(f"{entry['id']:<{width}}  {entry['description']}")
            if entry["observation"]:
                typer.echo(f"{'':<{width}}  obs: {entry['observation']}")
            if entry["actions"]:
                actions = ", ".join(f"{i} {n}" for i, n in enumerate(entry["actions"]))
                typer.echo(f"{'':<{width}}  actions: {actions}")
        if gymnasium_ids:
            typer.echo("")
            typer.echo(f"Gymnasium ({len(others)}):")
            for env_id in others:
                typer.echo(f"  {env_id}")
