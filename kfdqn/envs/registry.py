"""The project's own environments, by name.

Registration uses string entry points, so importing this module (or registering) does
not import PyBullet; the env module is imported only when an env is built.

Gymnasium 1.x no longer loads `gymnasium.envs` entry-point plugins, so `import kfdqn`
installs a hook that calls `register_envs()` once gymnasium is imported
(kfdqn.envs.autoregister); `kfdqn.envs.lookup.make_env` calls it too. After that
`gymnasium.make("robot-goal")` works; `gymnasium.make("kfdqn.envs:robot-goal")` works
without any prior import.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

_ROBOT_ENTRY_POINT = "kfdqn.envs.robots.env:RobotNavEnv"


@dataclass(frozen=True)
class ProjectEnv:
    """One registered env: its id, where its class lives, and what it is."""

    id: str
    entry_point: str
    description: str
    max_episode_steps: int | None = None
    kwargs: dict[str, Any] = field(default_factory=dict)
    observation: str = ""
    """Short human description of the observation vector (for `kfdqn envs`)."""
    actions: tuple[str, ...] = ()
    """Action names in index order (for `kfdqn envs`)."""


_ROBOT_OBS = (
    "float32 (93,): [0:90] lidar ranges in m (360 deg, ray i at (i-45)*4 deg, 0..3.5), "
    "[90] angle to target rad (+ = left), [91] distance to target m, [92] previous action"
)
_ROBOT_ACTIONS = ("turn_left", "turn_right", "forward")

# The robot envs truncate by themselves at `max_steps` (a constructor kwarg, default
# 300) rather than through Gymnasium's TimeLimit wrapper, so that the final `info`
# carries the trajectory also when time runs out; hence max_episode_steps=None here.
PROJECT_ENVS: dict[str, ProjectEnv] = {
    "robot-goal": ProjectEnv(
        id="robot-goal",
        entry_point=_ROBOT_ENTRY_POINT,
        description="PyBullet mobile robot reaching a target in an empty walled arena "
        "(paper section 5.5, Env1).",
        kwargs={"n_obstacles": 0},
        observation=_ROBOT_OBS,
        actions=_ROBOT_ACTIONS,
    ),
    "robot-obstacle": ProjectEnv(
        id="robot-obstacle",
        entry_point=_ROBOT_ENTRY_POINT,
        description="PyBullet mobile robot reaching a target past box and capsule "
        "obstacles laid out per episode (paper section 5.5, Env2).",
        kwargs={"n_obstacles": 5},
        observation=_ROBOT_OBS,
        actions=_ROBOT_ACTIONS,
    ),
}
"""Every env the project ships, by id."""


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
