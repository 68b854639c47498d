"""Training throughput (env steps per second) of KFDQN and DQN on the same machine.

Each algorithm runs the real agent code (act + store + one update per step at batch
64) on the env for `--steps` env steps after the buffer has reached `learning_starts`
(updates are running the whole time; KFDQN in its stage 2, HYAS + HYL + knowledge
update), single thread, in this one process. The two algorithms alternate in chunks of
`--chunk` steps (125: short enough that a burst of load from outside this process lands
on both alike; with 500, the ratio of one seed moved by ±0.05 between reruns). Several seeds,
and with `--repeats` the whole measurement several times over (the host's speed drifts
by tens of percent within minutes here, and the ratio with it); the median and spread
over every (repeat, seed) run are printed (and written as JSON with --out), both per
wall second and per CPU second of this process (the CPU figure is the steadier one on
a busy machine).

    .venv/bin/python benchmarks/throughput.py --env CartPole-v0 --rules rules/cartpole.kfr
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np


class Runner:
    """One agent on its own env, steppable in chunks (so two algorithms can alternate
    and share the machine's load fairly)."""

    def __init__(self, algo: str, env_id: str, rules: Path | None, seed: int) -> None:
        import torch

        from kfdqn.agents import build_agent
        from kfdqn.config import default_config
        from kfdqn.dsl import load_file
        from kfdqn.dsl.binding import spaces_of
        from kfdqn.envs.lookup import make_env
        from kfdqn.fuzzy import compile_knowledge
        from kfdqn.training.run import env_spaces

        torch.set_num_threads(1)
        config = default_config(env_id, algo)
        config.seed = seed
        if algo == "kfdqn":
            config.guided_episodes = 0  # measure stage 2 (HYAS + HYL), the dearer stage
        self.env = make_env(env_id)
        obs_dim, n_actions = env_spaces(self.env)
        knowledge = None
        if algo == "kfdqn":
            tree = load_file(rules, spaces_of(self.env))
            knowledge = compile_knowledge(tree, n_actions=n_actions, obs_dim=obs_dim)
        torch.manual_seed(seed)
        self.agent = build_agent(config, obs_dim, n_actions, np.random.default_rng(seed),
                                 knowledge)
        self.seed = seed
        self.episode = 0
        self.obs = None
        self.run(config.learning_starts)  # fill the buffer: every later step updates

    def run(self, n_steps: int) -> tuple[float, float]:
        """Step `n_steps` env steps; return the (wall, process CPU) seconds it took."""
        from kfdqn.training.loop import episode_seed

        agent, env = self.agent, self.env
        start, start_cpu = time.perf_counter(), time.process_time()
        for _ in range(n_steps):
            if self.obs is None:
                agent.begin_episode(self.episode)
                obs, _ = env.reset(seed=episode_seed(self.seed, self.episode))
                self.obs = np.array(obs, dtype=np.float32)
            obs = self.obs
            action = agent.act(obs)
            next_obs, reward, terminated, truncated, _ = env.step(action)
            next_obs = np.array(next_obs, dtype=np.float32)
            agent.observe(obs, action, float(reward), next_obs, terminated, truncated)
            self.obs = next_obs
            if terminated or truncated:
                agent.end_episode()
                self.episode += 1
                self.obs = None
        return time.perf_counter() - start, time.process_time() - start_cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="CartPole-v0")
    parser.add_argument("--rules", type=Path, default=Path("rules/cartpole.kfr"))
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--chunk", type=int, default=125,
                        help="env steps per turn of each algorithm")
    parser.add_argument("--repeats", type=int, default=1,
                        help="measure every seed this many times over")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    import torch

    results: dict[str, list[float]] = {"dqn": [], "kfdqn": []}
    cpu_results: dict[str, list[float]] = {"dqn": [], "kfdqn": []}
    ratios: list[float] = []
    cpu_ratios: list[float] = []
    chunk = max(1, args.chunk)
    runs = [(repeat, seed) for repeat in range(max(1, args.repeats))
            for seed in range(args.seeds)]
    from rich.console import Console
    from rich.progress import track

    progress = track(runs, description=f"{args.env}: timing", transient=True,
                     console=Console(stderr=True))
    for _, seed in progress:
        runners = {algo: Runner(algo, args.env, args.rules, seed) for algo in results}
        wall = dict.fromkeys(results, 0.0)
        cpu = dict.fromkeys(results, 0.0)
        for _ in range(max(1, args.steps // chunk)):
            # Alternate short chunks so that changing machine load hits both alike.
            for algo, runner in runners.items():
                w, c = runner.run(chunk)
                wall[algo] += w
                cpu[algo] += c
        steps = chunk * max(1, args.steps // chunk)
        for algo in results:
            results[algo].append(steps / wall[algo])
            cpu_results[algo].append(steps / cpu[algo])
        ratios.append(results["kfdqn"][-1] / results["dqn"][-1])
        cpu_ratios.append(cpu_results["kfdqn"][-1] / cpu_results["dqn"][-1])
    def spread(values: list[float]) -> dict:
        return {"median": statistics.median(values), "min": min(values), "max": max(values),
                "runs": values}

    table = {algo: spread(v) for algo, v in results.items()}
    cpu_table = {algo: spread(v) for algo, v in cpu_results.items()}
    ratio = statistics.median(ratios)
    cpu_ratio = statistics.median(cpu_ratios)
    report = {
        "env": args.env, "rules": str(args.rules), "steps_per_run": args.steps, "chunk": chunk,
        "seeds": list(range(args.seeds)), "repeats": max(1, args.repeats),
        "runs": [{"repeat": r, "seed": s} for r, s in runs], "steps_per_second": table,
        "kfdqn_over_dqn": ratio, "kfdqn_over_dqn_per_run": ratios,
        "steps_per_cpu_second": cpu_table, "kfdqn_over_dqn_cpu": cpu_ratio,
        "kfdqn_over_dqn_cpu_per_run": cpu_ratios, "torch": torch.__version__,
        "python": platform.python_version(), "machine": platform.machine(),
    }
    for algo, row in table.items():
        c = cpu_table[algo]
        print(f"{algo:6s} median {row['median']:7.0f} steps/s wall (min {row['min']:.0f}, "
              f"max {row['max']:.0f});  {c['median']:7.0f} steps per CPU-second "
              f"(min {c['min']:.0f}, max {c['max']:.0f});  {len(runs)} runs x {args.steps}")
    print(f"KFDQN / DQN = {ratio:.3f} wall, {cpu_ratio:.3f} CPU (median over {len(runs)} "
          "runs; per run wall " + ", ".join(f"{r:.2f}" for r in ratios) + ")")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
