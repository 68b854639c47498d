"""The states distill learns from, and greedy roll-outs of any policy.

Roll-out episode `i` resets the env with seed `base + i`; distill's bases (`SEED_BASES`)
lie far from the test seeds `kfdqn eval` (1) and the bench (10000 + seed) use, so its
states and returns come from starts the reported tests never see. Training resets use
hashed 32-bit seeds (`kfdqn.training.loop.episode_seed`), which a base could meet only
by chance.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SEED_BASES: dict[str, int] = {
    "gather": 7_000_000,
    "check": 7_250_000,
    "dagger": 7_500_000,
    "heldout": 8_000_000,
    "returns": 9_000_000,
}
"""The first reset seed of each kind of roll-out, plus 1000 per `--seed`."""

Chooser = Callable[[np.ndarray], np.ndarray]
"""Observations [B, D] float32 -> actions [B]."""


@dataclass
class Rollouts:
    states: np.ndarray
    """[N, D] float32: every observation an action was chosen in."""
    returns: list[float]
    successes: list[bool | None]


def seed_base(kind: str, seed: int) -> int:
    return SEED_BASES[kind] + 1000 * seed


def rollouts(env_id: str, choose: Chooser, episodes: int, first_seed: int,
             max_steps: int | None = None, keep_states: bool = True) -> Rollouts:
    """Greedy episodes of `choose`; episode `i` resets its own env with seed
    `first_seed + i`. The episodes run in lockstep, one batch of observations per
    step, so a policy costs one call per step of the longest episode rather than one
    per env step; each episode is exactly what it would be alone."""
    from kfdqn.envs.lookup import make_env
    from kfdqn.envs.success import episode_success

    envs = []
    try:
        for _ in range(episodes):
            envs.append(make_env(env_id))
        obs = [np.asarray(env.reset(seed=first_seed + i)[0], dtype=np.float32)
               for i, env in enumerate(envs)]
        returns = [0.0] * episodes
        lengths = [0] * episodes
        successes: list[bool | None] = [None] * episodes
        live = list(range(episodes))
        states: list[np.ndarray] = []
        while live:
            batch = np.stack([obs[i] for i in live])
            if keep_states:
                states.append(batch)
            actions = np.asarray(choose(batch)).reshape(-1)
            still = []
            for i, action in zip(live, actions, strict=True):
                new, reward, terminated, truncated, info = envs[i].step(int(action))
                returns[i] += float(reward)
                lengths[i] += 1
                if max_steps and lengths[i] >= max_steps:
                    truncated = True
                if terminated or truncated:
                    successes[i] = episode_success(env_id, terminated, truncated, info,
                                                   returns[i])
                else:
                    obs[i] = np.asarray(new, dtype=np.float32)
                    still.append(i)
            live = still
    finally:
        for env in envs:
            env.close()
    array = np.concatenate(states) if states else np.zeros((0, 0), dtype=np.float32)
    return Rollouts(array, returns, successes)


def buffer_states(run_dir: Path, limit: int, rng: np.random.Generator) -> np.ndarray:
    """Up to `limit` observations of the replay buffer in the run's last checkpoint
    (uniformly drawn, without replacement); none for agents that keep no buffer
    (REINFORCE, Actor-Critic)."""
    from kfdqn.rundir import CHECKPOINT_DIR
    from kfdqn.rundir.checkpoint import load_checkpoint

    payload = load_checkpoint(Path(run_dir) / CHECKPOINT_DIR)
    agent = payload.get("agent")
    buffer = agent.get("buffer") if isinstance(agent, dict) else None
    arrays = buffer.get("arrays") if isinstance(buffer, dict) else None
    if not isinstance(arrays, dict) or "obs" not in arrays:
        return np.zeros((0, 0), dtype=np.float32)
    obs = np.asarray(arrays["obs"].numpy(), dtype=np.float32)
    obs = obs[np.isfinite(obs).all(axis=1)]
    if len(obs) > limit:
        obs = obs[np.sort(rng.choice(len(obs), size=limit, replace=False))]
    return obs
