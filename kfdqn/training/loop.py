"""The episode loop shared by every algorithm.

Episode i resets the env with a seed derived from (config.seed, i), so an episode's
start state does not depend on what happened before it, and a resumed run replays the
same episodes. One JSON line per finished episode goes to `metrics.jsonl` (flushed at
once, so a killed run loses at most the episode in flight).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from typing import IO, Any

import numpy as np

from kfdqn.agents.base import Agent
from kfdqn.config import TrainConfig
from kfdqn.envs.success import episode_success
from kfdqn.errors import TrainingDiverged


def episode_seed(seed: int, episode: int) -> int:
    """The reset seed of training episode `episode` (a 32-bit value)."""
    return int(np.random.SeedSequence([seed, 0, episode]).generate_state(1)[0])


def success_of(env_id: str, terminated: bool, truncated: bool, info: dict,
               episode_return: float | None = None) -> bool | None:
    """An episode's success, as play and the bench count it too
    (kfdqn.envs.success.episode_success)."""
    return episode_success(env_id, terminated, truncated, info, episode_return)


class DivergedAt(TrainingDiverged):
    """A NaN/inf loss; carries the episode it happened in."""

    def __init__(self, message: str, episode: int, hint: str | None = None) -> None:
        super().__init__(message, hint=hint)
        self.episode = episode


def run_episodes(
    env,
    agent: Agent,
    config: TrainConfig,
    start_episode: int,
    metrics_file: IO[str],
    env_steps: int,
    wall_offset: float,
    on_episode: Callable[[dict[str, Any]], None] | None = None,
    on_checkpoint: Callable[[int, int, float], None] | None = None,
) -> tuple[int, float]:
    """Train episodes `start_episode … config.episodes − 1`. After each episode its
    record is written and `on_episode(record)` called; after every
    `checkpoint_every`-th episode and the last, `on_checkpoint(next_episode, env_steps,
    wall_time)`. Returns (env_steps, wall_time). Raises DivergedAt on a NaN loss
    (before writing that episode's record or any checkpoint)."""
    started = time.perf_counter()
    time_limit = config.max_episode_steps
    env_id = config.env_id
    for episode in range(start_episode, config.episodes):
        agent.begin_episode(episode)
        obs, info = env.reset(seed=episode_seed(config.seed, episode))
        obs = np.array(obs, dtype=np.float32)
        episode_return = 0.0
        length = 0
        terminated = truncated = False
        while True:
            action = agent.act(obs)
            next_obs, reward, terminated, truncated, info = env.step(action)
            # Own copy: the agent keeps references (and envs may reuse their arrays).
            next_obs = np.array(next_obs, dtype=np.float32)
            length += 1
            if time_limit and length >= time_limit:
                truncated = True
            reward = float(reward)
            agent.observe(obs, action, reward, next_obs, terminated, truncated)
            episode_return += reward
            obs = next_obs
            if terminated or truncated:
                break
        env_steps += length
        logged = agent.end_episode()
        for key in ("loss", "knowledge_loss"):
            value = logged[key]
            if value is not None and not math.isfinite(value):
                raise DivergedAt(f"the {key.replace('_', ' ')} became {value} in episode "
                                 f"{episode}", episode)
        record = {
            "episode": episode,
            "return": episode_return,
            "length": length,
            "success": success_of(env_id, terminated, truncated, info, episode_return),
            "stage": logged["stage"],
            "env_steps": env_steps,
            "loss": logged["loss"],
            "knowledge_loss": logged["knowledge_loss"],
            "m": logged["m"],
            "controller": logged.get("controller"),
            "wall_time": round(wall_offset + time.perf_counter() - started, 4),
        }
        metrics_file.write(json.dumps(record) + "\n")
        metrics_file.flush()
        if on_episode is not None:
            on_episode(record)
        finished = episode + 1
        if on_checkpoint is not None and (
                finished % config.checkpoint_every == 0 or finished == config.episodes):
            on_checkpoint(finished, env_steps, wall_offset + time.perf_counter() - started)
    return env_steps, wall_offset + time.perf_counter() - started
