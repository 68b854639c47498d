"""An offline check of "final greedy trials" on finished KFDQN runs (validation seeds).

Per run: each controller (hybrid, Q, the written rules) plays K greedy episodes from
the run's final checkpoint (reset seeds 70000 + 10·seed + k, never a training or test
seed); the controller with the best mean of the first 3 (`win3`) and of all 5
(`win5`) would be deployed. Beside it, every controller's greedy test return on the
bench's test (seed 10000 + seed, as many episodes as the run's test.json, reset once)
and the test of the leader the run deployed. One JSON line per run is appended to
--out (the committed trials_offline.jsonl came from this script, run with
PYTHONPATH at commit c65d0a7).

    python trials_offline.py --out trials_offline.jsonl RUN_DIR [RUN_DIR ...]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from kfdqn.envs.lookup import make_env
from kfdqn.training.evaluate import load_agent

CONTROLLERS = ("hybrid", "q", "rules")
K = 5


def episode_return(env, agent, policy: str, seed: int | None, cap: int) -> float:
    """One greedy episode of `policy`; `seed` None continues the env's own stream."""
    obs, _ = env.reset(seed=seed)
    total, steps, done = 0.0, 0, False
    while not done:
        action = agent.greedy_action(np.asarray(obs, np.float32), policy)
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        steps += 1
        done = terminated or truncated or bool(cap and steps >= cap)
    return total


def check(run: Path) -> dict:
    config, agent = load_agent(run)
    env = make_env(config.env_id)
    test = json.loads((run / "test.json").read_text())["result"]
    trial_seeds = [70000 + 10 * config.seed + k for k in range(K)]
    played = {name: [episode_return(env, agent, name, seed, config.max_episode_steps)
                     for seed in trial_seeds] for name in CONTROLLERS}
    tests = {name: float(np.mean([
        episode_return(env, agent, name, 10000 + config.seed if index == 0 else None, 0)
        for index in range(test["episodes"])])) for name in CONTROLLERS}
    row = {"run": f"{run.parent.parent.name}/{run.name}", "leader": agent.leader,
           "leader_test": test["mean_return"], "tests": tests, "played": played}
    for k in (3, 5):
        means = {name: float(np.mean(values[:k])) for name, values in played.items()}
        row[f"win{k}"] = max(CONTROLLERS, key=means.__getitem__)  # ties: hybrid, q, rules
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("runs", type=Path, nargs="+")
    args = parser.parse_args()
    for run in args.runs:
        row = check(run)
        print(f"{row['run']}: leader {row['leader']} {row['leader_test']:.1f} | "
              f"K3 {row['win3']} {row['tests'][row['win3']]:.1f}", flush=True)
        with open(args.out, "a", encoding="utf-8") as out:
            out.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
