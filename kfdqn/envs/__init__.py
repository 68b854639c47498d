"""Environments: lookup by name (`kfdqn.envs.lookup.make_env`) and the project's own
PyBullet robot envs (`robot-goal`, `robot-obstacle`).

Importing `kfdqn` arranges for these envs to be registered with Gymnasium as soon as
Gymnasium is imported (kfdqn.envs.autoregister), so `gymnasium.make("robot-goal")`
works in any program that imported kfdqn; `gymnasium.make("kfdqn.envs:robot-goal")`
works without it. Nothing here imports pybullet until an env is built.
"""

from kfdqn.envs.registry import PROJECT_ENVS, register_envs

__all__ = ["PROJECT_ENVS", "register_envs"]
