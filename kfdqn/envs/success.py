"""What counts as an episode's success: one definition for `play`, `train` (metrics and
summary.json), `eval` and the bench, so the same episode never reads as a success in
one report and n/a in another (CartPole's `play` said n/a while the bench showed a
percentage; Acrobot's `play` counted successes its training summary did not).

In order:
1. the env's own flag, `info["is_success"]` or `info["success"]` (the robot envs);
2. MountainCar and Acrobot: reaching the goal (the flag, the tip above the line), which
   is what ends (terminates) their episodes; a time limit truncates instead;
3. the return bar the project's figures use for the env (`kfdqn.metrics.presets`,
   `success_return`: the paper's CartPole-v0 rule, return 200);
4. otherwise None: the env defines no success (e.g. CartPole-v1).
"""

from __future__ import annotations

from typing import Any

from kfdqn.metrics.presets import spec_for

GOAL_BY_TERMINATION = ("mountaincar", "acrobot")
"""Env families (lower case) whose episodes terminate exactly when the goal is reached."""


def episode_success(env_id: str, terminated: bool, truncated: bool, info: dict[str, Any],
                    episode_return: float | None) -> bool | None:
    """True/False when the env (or the project's figures for it) defines success for an
    episode that ended with these values; None when it defines none."""
    for key in ("is_success", "success"):
        if key in info:
            return bool(info[key])
    name = env_id.lower()
    if any(family in name for family in GOAL_BY_TERMINATION):
        return bool(terminated)

    bar = spec_for(env_id).success_return
    if bar is not None and episode_return is not None:
        return bool(episode_return >= bar)
    return None
