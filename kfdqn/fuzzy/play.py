"""The knowledge alone: the compiled rules act greedily in an env, nothing learns.

This is the bar every learner is held to (a guided learner that ends below its own
prior has learned nothing), so it is a library function the benchmarks call too.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable
from typing import Any

import gymnasium
import torch

from kfdqn.envs.lookup import make_env
from kfdqn.envs.success import episode_success
from kfdqn.errors import KfdqnError
from kfdqn.fuzzy.module import FuzzyKnowledge


class EnvMismatchError(KfdqnError):
    """The rule file does not fit the env (observation or action space)."""


def check_fits(knowledge: FuzzyKnowledge, env, rules_name: str = "the rules") -> None:
    """Raise `EnvMismatchError` unless the env's spaces suit the knowledge: a 1-D Box
    observation long enough for every input, and a Discrete action space with at least
    as many actions as the knowledge scores."""
    obs_space, act_space = env.observation_space, env.action_space
    if not isinstance(act_space, gymnasium.spaces.Discrete):
        raise EnvMismatchError(
            f"{rules_name} choose among discrete actions, but the env's action space is "
            f"{act_space}",
            hint="use an env with a Discrete action space",
        )
    if not isinstance(obs_space, gymnasium.spaces.Box) or len(obs_space.shape) != 1:
        raise EnvMismatchError(
            f"{rules_name} read a flat observation vector, but the env's observation "
            f"space is {obs_space}",
            hint="use an env with a 1-D Box observation space",
        )
    n_actions = int(act_space.n)
    if knowledge.theta.shape[0] > n_actions:
        extra = knowledge.action_names[n_actions:]
        raise EnvMismatchError(
            f"{rules_name} score {knowledge.theta.shape[0]} actions ({', '.join(extra)} "
            f"beyond the env's range), but the env has {n_actions}",
            hint=f"use action indices between 0 and {n_actions - 1}",
        )
    try:
        knowledge.bind(int(obs_space.shape[0]))
    except KfdqnError as error:
        raise EnvMismatchError(
            f"{rules_name} do not fit the env's observation: {error.message}",
            hint=error.hint,
        ) from error


def play_episodes(
    knowledge: FuzzyKnowledge,
    env_id: str,
    episodes: int,
    seed: int,
    *,
    render_mode: str | None = None,
    on_episode: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run `episodes` greedy episodes of the knowledge alone; episode `i` resets with
    seed `seed + i`, so a run is reproducible and any one episode can be replayed.

    Returns one dict per episode: `episode`, `seed`, `return`, `length`, `success`
    (bool, or None when the env defines no success), `terminated`, `truncated`.
    """
    env = make_env(env_id, render_mode=render_mode)
    try:
        return _play(knowledge, env, env_id, episodes, seed, on_episode)
    except gymnasium.error.DependencyNotInstalled as error:
        # Rendering is the usual culprit (pygame); the env itself was built fine.
        raise KfdqnError(
            f"cannot run {env_id} with rendering: {error}",
            hint="install the package named above, or play without --render",
        ) from error
    finally:
        env.close()


def _play(
    knowledge: FuzzyKnowledge,
    env,
    env_id: str,
    episodes: int,
    seed: int,
    on_episode: Callable[[dict[str, Any]], None] | None,
) -> list[dict[str, Any]]:
    results: list[dict[str, Any]] = []
    check_fits(knowledge, env)
    dtype = knowledge.theta.dtype
    with torch.no_grad():
        for i in range(episodes):
            obs, info = env.reset(seed=seed + i)
            total, length = 0.0, 0
            terminated = truncated = False
            while not (terminated or truncated):
                obs_D = torch.as_tensor(obs, dtype=dtype)
                action = int(knowledge.greedy_action(obs_D))
                obs, reward, terminated, truncated, info = env.step(action)
                total += float(reward)
                length += 1
            # The same definition train, eval and the bench use.
            success = episode_success(env_id, terminated, truncated, info, total)
            result = {
                "episode": i, "seed": seed + i, "return": total, "length": length,
                "success": success, "terminated": bool(terminated),
                "truncated": bool(truncated),
            }
            results.append(result)
            if on_episode is not None:
                on_episode(result)
    return results


def summarize(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean, median, min and max of return and length; the success rate (None when the
    env defines no success)."""
    returns = [r["return"] for r in results]
    lengths = [r["length"] for r in results]
    successes = [r["success"] for r in results if r["success"] is not None]

    def stats(values: list[float]) -> dict[str, float]:
        return {
            "mean": statistics.fmean(values),
            "median": statistics.median(values),
            "min": min(values),
            "max": max(values),
            "std": statistics.pstdev(values) if len(values) > 1 else 0.0,
        }

    return {
        "episodes": len(results),
        "return": stats(returns) if returns else None,
        "length": stats(lengths) if lengths else None,
        "success_rate": (sum(successes) / len(successes)) if successes else None,
    }
