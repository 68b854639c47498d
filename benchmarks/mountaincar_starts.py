"""Where a MountainCar agent loses its steps: the test episodes by start position.

MountainCar-v0 starts at rest at a position drawn uniformly from [-0.6, -0.4]. The
issue's test floor (mean return ≥ −110 over the paper's 500 test episodes) asks for
close to the best possible play from every start. This script replays the test starts
(the env reset once with the test seed, then on from there, as `kfdqn eval` does) for
each trained run and for each of its policies (`agent`: the hybrid action; `q`: argmax
Q; `knowledge`: the rules), and sets them beside a reference: the best of 160
bang-bang policies per start ("push one way for k steps, then push along the velocity",
k < 80, either first direction), found by simulation. The reference is not the
optimum; it is a bar a policy can beat by a step or two.

    PYTHONPATH=. .venv/bin/python benchmarks/mountaincar_starts.py RUN_DIR [RUN_DIR ...] \
        [--episodes 500] [--seed 1] [--out benchmarks/results/MountainCar-v0/starts.md]

The dynamics are gymnasium's MountainCar-v0 written out in Python floats for speed
(`reference_return` runs 160 episodes per start); `check_dynamics` compares them with
the env step by step before anything is measured.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from kfdqn.atomic import atomic_write_text

FORCE, GRAVITY, MAX_SPEED = 0.001, 0.0025, 0.07
MIN_POSITION, MAX_POSITION, GOAL_POSITION = -1.2, 0.6, 0.5
LIMIT = 200
POLICIES = ("agent", "q", "knowledge")
BINS = np.linspace(-0.6, -0.4, 11)


def step(position: float, velocity: float, action: int) -> tuple[float, float, bool]:
    """One step of MountainCar-v0 (gymnasium's `MountainCarEnv.step`)."""
    velocity += (action - 1) * FORCE + math.cos(3 * position) * (-GRAVITY)
    velocity = min(max(velocity, -MAX_SPEED), MAX_SPEED)
    position += velocity
    position = min(max(position, MIN_POSITION), MAX_POSITION)
    if position == MIN_POSITION and velocity < 0:
        velocity = 0.0
    return position, velocity, position >= GOAL_POSITION and velocity >= 0


def check_dynamics(starts: list[float], seed: int = 0) -> None:
    """Raise if `step` drifts from the env's own step on random actions."""
    import gymnasium

    env = gymnasium.make("MountainCar-v0").unwrapped
    rng = np.random.default_rng(seed)
    for x0 in starts[:20]:
        env.reset()
        env.state = np.array([x0, 0.0])
        position, velocity = x0, 0.0
        for _ in range(LIMIT):
            action = int(rng.integers(3))
            obs, _, terminated, _, _ = env.step(action)
            position, velocity, done = step(position, velocity, action)
            if abs(obs[0] - position) > 1e-5 or abs(obs[1] - velocity) > 1e-6 \
                    or terminated != done:
                raise RuntimeError("the written-out dynamics differ from gymnasium's")
            if done:
                break
    env.close()


def bang_bang_return(x0: float, first: int, steps: int) -> int:
    position, velocity = x0, 0.0
    for t in range(LIMIT):
        action = first if t < steps else (2 if velocity >= 0 else 0)
        position, velocity, done = step(position, velocity, action)
        if done:
            return -(t + 1)
    return -LIMIT


def reference_return(x0: float) -> int:
    return max(bang_bang_return(x0, first, k) for first in (0, 2) for k in range(80))


def test_starts(episodes: int, seed: int) -> list[float]:
    """The start positions of `kfdqn eval`'s episodes (one reset with `seed`, then on)."""
    import gymnasium

    env = gymnasium.make("MountainCar-v0")
    starts = []
    for index in range(episodes):
        env.reset(seed=seed if index == 0 else None)
        starts.append(float(env.unwrapped.state[0]))  # exact; the observation is float32
    env.close()
    return starts


def policy_return(choose, x0: float) -> int:
    position, velocity = x0, 0.0
    for t in range(LIMIT):
        action = choose(np.array([position, velocity], dtype=np.float32))
        position, velocity, done = step(position, velocity, action)
        if done:
            return -(t + 1)
    return -LIMIT


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="KFDQN run directories")
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)

    from kfdqn.errors import KfdqnError
    from kfdqn.training.evaluate import load_agent

    starts = test_starts(args.episodes, args.seed)
    check_dynamics(starts)
    reference = np.array([reference_return(x0) for x0 in starts], dtype=float)
    x0 = np.array(starts)
    rows: dict[str, np.ndarray] = {"reference": reference}
    for run_dir in args.runs:
        try:
            config, agent = load_agent(run_dir)
        except KfdqnError as error:
            sys.stderr.write(f"error: {error.message}\n")
            return 1
        if config.algo != "kfdqn" or config.env_id != "MountainCar-v0":
            sys.stderr.write(f"error: {run_dir} is not a KFDQN run on MountainCar-v0\n")
            return 1
        for policy in POLICIES:
            returns = [policy_return(lambda obs, p=policy, a=agent: a.greedy_action(obs, p), s)
                       for s in starts]
            rows[f"{_run_label(run_dir)} {policy}"] = np.array(returns, dtype=float)
    text = render(rows, x0, args)
    if args.out is not None:
        atomic_write_text(args.out, text)
        print(args.out)
    else:
        print(text)
    return 0


def _run_label(run_dir: Path) -> str:
    """`bench/kfdqn-seed0` for a bench's run (OUT/runs/<run>), else the dir's name."""
    run_dir = run_dir.resolve()
    if run_dir.parent.name == "runs":
        return f"{run_dir.parent.parent.name}/{run_dir.name}"
    return run_dir.name


def render(rows: dict[str, np.ndarray], x0: np.ndarray, args) -> str:
    names = list(rows)
    lines = [
        "# MountainCar-v0: test return by start position",
        "",
        f"Command: `PYTHONPATH=. .venv/bin/python benchmarks/mountaincar_starts.py "
        f"{' '.join(str(r) for r in args.runs)} --episodes {args.episodes} --seed "
        f"{args.seed}`",
        "",
        f"{args.episodes} test starts (reset seed {args.seed}, then on). `reference`: the "
        "best bang-bang policy per start (see the script); the other columns are each "
        "run's policies. Cells: mean return over the starts in the bin.",
        "",
        "| start position | starts | " + " | ".join(names) + " |",
        "|---|---|" + "---|" * len(names),
    ]
    for low, high in zip(BINS[:-1], BINS[1:], strict=True):
        inside = (x0 >= low) & (x0 < high) if high < BINS[-1] else (x0 >= low) & (x0 <= high)
        if not inside.any():
            continue
        cells = " | ".join(f"{rows[name][inside].mean():.1f}" for name in names)
        lines.append(f"| {low:.2f} … {high:.2f} | {int(inside.sum())} | {cells} |")
    cells = " | ".join(f"**{rows[name].mean():.1f}**" for name in names)
    lines.append(f"| all | {len(x0)} | {cells} |")
    lines.append("")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
