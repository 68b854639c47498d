"""Environments: lookup by name (`kfdqn.envs.lookup.make_env`) and the project's own
PyBullet robot envs (`robot-goal`, `robot-obstacle`).

Importing this package registers the project's envs with Gymnasium (it imports
gymnasium, never pybullet), so `gymnasium.make("robot-goal")` works afterwards.
"""

from kfdqn.envs.registry import PROJECT_ENVS, register_envs

register_envs()

__all__ = ["PROJECT_ENVS", "register_envs"]
