"""How fast the robot envs step (issue 6's target: >= 3,000 env steps/s for
robot-obstacle with 90 rays, random actions, on this CPU).

    .venv/bin/python benchmarks/robot_env_speed.py  # -> benchmarks/results/robot_env_speed.md

Each round builds nothing new: one env per id, `--steps` uniformly random actions
(from a seeded numpy generator), resetting whenever an episode ends, as a training loop
does, so resets (new layouts) are part of the cost. Per round we record steps per
second of wall time and of this process's CPU time; the report gives the median and
spread (min, max) over `--rounds` rounds. Other helpers share the machine's two cores,
so wall time is inflated when they are busy; CPU time is not, and the target is judged
on the CPU-time median (the wall median is shown beside it).
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import gymnasium
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import kfdqn.envs  # noqa: E402, F401  (registers the robot envs)

RESULTS = ROOT / "benchmarks" / "results"
TARGET_STEPS_PER_S = 3000.0


def one_round(env: gymnasium.Env, steps: int, seed: int) -> tuple[float, float, int]:
    """(wall steps/s, CPU steps/s, episodes finished) for `steps` random actions."""
    actions = np.random.default_rng(seed).integers(0, 3, size=steps)
    env.reset(seed=seed)
    episodes = 0
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(int(action))
        if terminated or truncated:
            episodes += 1
            env.reset()
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    return steps / wall, steps / cpu, episodes


def measure(env_id: str, rounds: int, steps: int) -> dict:
    env = gymnasium.make(env_id)
    one_round(env, 500, seed=10_000)  # warm-up: imports, first layout
    walls, cpus, episodes = [], [], []
    for r in range(rounds):
        wall, cpu, n = one_round(env, steps, seed=r)
        walls.append(wall)
        cpus.append(cpu)
        episodes.append(n)
    cfg = env.unwrapped.cfg
    env.close()
    return {"env": env_id, "rays": cfg.n_rays, "obstacles": cfg.n_obstacles,
            "wall": walls, "cpu": cpus, "episodes": episodes}


def versions() -> dict[str, str]:
    from importlib.metadata import version

    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"python": platform.python_version(), "pybullet": version("pybullet"),
            "gymnasium": gymnasium.__version__, "numpy": np.__version__,
            "cpu": f"{cpu} ({os.cpu_count()} cores)", "platform": platform.platform()}


def fmt(values: list[float]) -> str:
    return f"{statistics.median(values):,.0f} ({min(values):,.0f}–{max(values):,.0f})"


def report(results: list[dict], rounds: int, steps: int, load: tuple) -> str:
    lines = [
        "# Robot env speed",
        "",
        f"Command: `.venv/bin/python benchmarks/robot_env_speed.py --rounds {rounds} "
        f"--steps {steps}`",
        f"Date: {dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}; "
        f"load average at start {load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f} "
        "(other jobs share the cores: judge by CPU time).",
        "",
        f"{rounds} rounds × {steps:,} uniformly random actions per env (round r uses "
        "seed r), resets included whenever an episode ends. Steps per second, median "
        "(min–max) over rounds.",
        "",
        "| env | lidar rays | obstacles | steps/s (CPU time) | steps/s (wall) | "
        "episodes per round (median) | target |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in results:
        target = ""
        if r["env"] == "robot-obstacle":
            ok = statistics.median(r["cpu"]) >= TARGET_STEPS_PER_S
            target = f"≥ {TARGET_STEPS_PER_S:,.0f}: {'met' if ok else 'NOT met'}"
        lines.append(f"| {r['env']} | {r['rays']} | {r['obstacles']} | {fmt(r['cpu'])} | "
                     f"{fmt(r['wall'])} | {statistics.median(r['episodes']):.0f} | {target} |")
    lines += ["", "Versions:", ""]
    lines += [f"- {k}: {v}" for k, v in versions().items()]
    lines += ["", "What a step costs: one `rayTestBatch` of 90 rays (walls are four "
              "planes, obstacles boxes and capsules), the unicycle update in Python, and "
              "building the observation; no `stepSimulation`.", ""]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--out", type=Path, default=RESULTS / "robot_env_speed.md")
    args = parser.parse_args()
    load = os.getloadavg()
    results = [measure(env_id, args.rounds, args.steps)
               for env_id in ("robot-obstacle", "robot-goal")]
    text = report(results, args.rounds, args.steps, load)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile("w", dir=args.out.parent, delete=False,
                                     suffix=".tmp", encoding="utf-8") as handle:
        handle.write(text)
    os.replace(handle.name, args.out)
    sys.stdout.write(f"{args.out}\n")
    sys.stderr.write(text)


if __name__ == "__main__":
    main()
