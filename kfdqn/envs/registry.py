"""The project's own environments, by name.

Registration uses string entry points, so importing this module (or registering) does
not import PyBullet; the env module is imported only when an env is built. Gymnasium
also finds these through the `gymnasium.envs` entry point in pyproject.toml, so
`gymnasium.make("robot-goal")` works once kfdqn is installed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class ProjectEnv:
    """One registered env: its id, where its class lives, and what it is."""

    id: str
    entry_point: str
    description: str
    max_episode_steps: int | None = None
    kwargs: dict[str, Any] = field(default_factory=dict)


PROJECT_ENVS: dict[str, ProjectEnv] = {}
"""Filled by the robot env package (kfdqn.envs.robots) declarations below."""


def register_envs() -> None:
    """Register every project env with Gymnasium (idempotent)."""
    import gymnasium

    for spec in PROJECT_ENVS.values():
        if spec.id in gymnasium.registry:
            continue
        gymnasium.register(
            id=spec.id,
            entry_point=spec.entry_point,
            max_episode_steps=spec.max_episode_steps,
            kwargs=dict(spec.kwargs),
        )
