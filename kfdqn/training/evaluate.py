"""`evaluate(run_dir, episodes, seed)`: greedy test episodes of a trained agent.

The agent is rebuilt from the run directory (`config.toml`, `rules.kfr`,
`checkpoints/last.pt`) and acts without exploration. Seeding follows the paper's test
(section 5.4): the env is reset once with `seed` (default: the config's `eval_seed`, 1)
and then runs on from there; training resets use seeds derived from (seed, episode),
so test start states are ones training did not see.

Policies: `agent` (default) — the agent's own greedy rule: argmax Q for the DQN family
and no-hyas KFDQN; for KFDQN the controller its training evidence favours (the hybrid
action h1·softmax(kf) + h2·softmax(Q), argmax Q, or the rules as written); the most
probable action for the policy-gradient agents; `q` — argmax Q; `knowledge` — the
learned guiding knowledge's action a_f; `rules` — the rules as written.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from kfdqn.agents import build_agent
from kfdqn.config import MAX_SEED
from kfdqn.config.algorithms import ALGORITHMS, needs_rules
from kfdqn.envs.lookup import make_env
from kfdqn.envs.trust import check_file_env
from kfdqn.errors import UsageError
from kfdqn.rundir import CHECKPOINT_DIR, CONFIG_NAME, RULES_NAME, read_run_config
from kfdqn.rundir.checkpoint import CheckpointError, load_checkpoint
from kfdqn.training.loop import success_of
from kfdqn.training.run import compile_rules, env_spaces, load_rules, obs_bounds

POLICIES = ("agent", "q", "knowledge", "rules")


def load_agent(run_dir: Path, allow_import: bool = False):
    """(config, agent) of a run directory, with the last checkpoint loaded. The env its
    config.toml names may be code (module:Name) only with `allow_import`: a run
    directory is a file someone may have sent (kfdqn.envs.trust)."""
    run_dir = Path(run_dir)
    config = read_run_config(run_dir, hint="pass the --out directory of a `kfdqn train` run")
    check_file_env(config.env_id, str(run_dir / CONFIG_NAME), allow_import)
    env = make_env(config.env_id)
    obs_dim, n_actions = env_spaces(env)
    knowledge = None
    if needs_rules(config.algo):
        tree = load_rules(run_dir / RULES_NAME, env)
        knowledge = compile_rules(tree, n_actions, obs_dim, config)
    bounds = obs_bounds(env)
    env.close()
    torch.set_num_threads(1)
    agent = build_agent(config, obs_dim, n_actions, np.random.default_rng(0), knowledge,
                        bounds)
    payload = load_checkpoint(run_dir / CHECKPOINT_DIR)
    try:
        agent.load_acting_state(payload["agent"])
    except (KeyError, ValueError, RuntimeError) as error:
        raise CheckpointError(f"the checkpoint in {run_dir} does not fit its config: {error}",
                              hint="the run directory was edited or written by another "
                                   "kfdqn version") from None
    return config, agent


def evaluate(run_dir: Path, episodes: int | None = None, seed: int | None = None,
             policy: str = "agent", allow_import: bool = False) -> dict[str, Any]:
    """Run `episodes` greedy test episodes; return success rate, mean/std/min/max of
    the return and the per-episode returns."""
    if policy not in POLICIES:
        raise UsageError(f"unknown policy {policy!r}", hint=f"one of {', '.join(POLICIES)}")
    config, agent = load_agent(run_dir, allow_import)
    if policy in ("knowledge", "rules") and not needs_rules(config.algo):
        raise UsageError(f"policy {policy!r} needs a KFDQN run")
    if policy == "q" and not ALGORITHMS[config.algo].has_q_network:
        raise UsageError(f"policy 'q' needs a Q-network; {config.algo} has none")
    episodes = config.eval_episodes if episodes is None else episodes
    if episodes < 1:
        raise UsageError("--episodes must be at least 1")
    seed = config.eval_seed if seed is None else seed
    if not 0 <= seed <= MAX_SEED:
        # eval_seed comes from the run's config.toml, which may have been edited.
        raise UsageError(f"test seed {seed} is outside 0…{MAX_SEED}",
                         hint="pass --seed N, or fix eval_seed in the run's config.toml")
    if needs_rules(config.algo):  # KFDQN's greedy_action takes the policy
        def choose(obs: np.ndarray) -> int:
            return agent.greedy_action(obs, policy)
    else:
        choose = agent.greedy_action

    env = make_env(config.env_id)
    returns, lengths, successes = [], [], []
    try:
        for index in range(episodes):
            obs, info = env.reset(seed=seed if index == 0 else None)
            obs = np.asarray(obs, dtype=np.float32)
            total, length = 0.0, 0
            terminated = truncated = False
            while not (terminated or truncated):
                obs, reward, terminated, truncated, info = env.step(choose(obs))
                obs = np.asarray(obs, dtype=np.float32)
                total += float(reward)
                length += 1
                if config.max_episode_steps and length >= config.max_episode_steps:
                    truncated = True
            returns.append(total)
            lengths.append(length)
            successes.append(success_of(config.env_id, terminated, truncated, info, total))
    finally:
        env.close()
    returns_arr = np.asarray(returns)
    known = [s for s in successes if s is not None]
    return {
        "run_dir": str(run_dir),
        "algo": config.algo,
        "env_id": config.env_id,
        "policy": policy,
        "episodes": episodes,
        "seed": seed,
        "success_rate": (sum(known) / len(known)) if known else None,
        "mean_return": float(returns_arr.mean()),
        "std_return": float(returns_arr.std()),
        "min_return": float(returns_arr.min()),
        "max_return": float(returns_arr.max()),
        "mean_length": float(np.mean(lengths)),
        "returns": returns,
    }
