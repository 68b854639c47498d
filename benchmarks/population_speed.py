"""How much faster is a population than its seeds one by one? (issue 16, speed)

    .venv/bin/python benchmarks/population_speed.py [--episodes 500]
        [--curve-episodes 100] [--curve 1,2,5,10,20,50] [--out DIR]

Every figure is one `kfdqn train` process on CartPole-v0 with the paper's settings
(the shipped rules for KFDQN), timed from outside (wall clock, and the process's CPU
time: on a shared machine the wall clock includes waiting for a core):

* for KFDQN and DQN, `--episodes` episodes: seed 0 alone (`--seed 0`, the single-run
  path) and seeds 0–9 in one process (`--seeds 0-9`): the wall-time ratio, and the
  aggregate env steps per second of each;
* single-seed KFDQN's env steps/s over single-seed DQN's;
* KFDQN populations of N = `--curve` seeds for `--curve-episodes` episodes: wall time
  against N, as a table and a plot.

Writes DIR/speed.md, DIR/speed.json and DIR/speed.png.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RULES = ROOT / "rules" / "cartpole.kfr"
ENV = "CartPole-v0"


def _kfdqn(*args: str) -> list[str]:
    return [sys.executable, "-c", "from kfdqn.cli.app import run; run()", *args]


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def train(algo: str, episodes: int, seeds: str | None, work: Path) -> dict:
    """One timed `kfdqn train` process; its wall and CPU seconds and env steps."""
    out = work / f"{algo}-{seeds or 'single'}-{episodes}"
    shutil.rmtree(out, ignore_errors=True)
    command = _kfdqn("train", "--env", ENV, "--algo", algo, "--episodes", str(episodes), "-q",
                     "--out", str(out))
    if algo == "kfdqn":
        command += ["--rules", str(RULES)]
    command += ["--seeds", seeds] if seeds else ["--seed", "0"]
    load_before = os.getloadavg()[0]
    cpu_before, started = _children_cpu(), time.perf_counter()
    done = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                          check=False)
    wall, cpu = time.perf_counter() - started, _children_cpu() - cpu_before
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{done.stderr}")
    summaries = ([out / "summary.json"] if not seeds else sorted(out.glob("seed-*/summary.json")))
    steps = sum(json.loads(path.read_text())["env_steps"] for path in summaries)
    shutil.rmtree(out)
    return {"algo": algo, "episodes": episodes, "seeds": seeds or "0", "n_seeds": len(summaries),
            "wall_s": wall, "cpu_s": cpu, "env_steps": steps, "steps_per_s": steps / wall,
            "load_before": load_before}


def render(results: dict) -> str:
    lines = ["# Population speed: many seeds in one process", "",
             f"Command: `{results['command']}`", "",
             f"- code: commit {results['commit']}; {results['machine']}",
             f"- versions: {results['versions']}",
             "- every row is one `kfdqn train` process on CartPole-v0, paper settings; CPU "
             "is the process's user + system time; load is the 1-minute load average when "
             "it started (the machine is shared: wall time includes waiting for a core)", "",
             "## 10 seeds in one process against one seed alone", "",
             "| algorithm | episodes | run | seeds | wall s | CPU s | env steps | "
             "env steps/s | load |", "|---|---|---|---|---|---|---|---|---|"]
    for row in results["runs"]:
        lines.append(f"| {row['algo']} | {row['episodes']} | "
                     f"{'population' if row['n_seeds'] > 1 else 'single'} | {row['seeds']} | "
                     f"{row['wall_s']:.0f} | {row['cpu_s']:.0f} | {row['env_steps']:,} | "
                     f"{row['steps_per_s']:.0f} | {row['load_before']:.1f} |")
    lines += ["", "| ratio | value | target |", "|---|---|---|"]
    for name, value, target in results["ratios"]:
        lines.append(f"| {name} | {value:.2f} | {target} |")
    lines += ["", f"## Wall time against the number of seeds (KFDQN, "
              f"{results['curve_episodes']} episodes)", "",
              "| seeds | wall s | CPU s | env steps | env steps/s | wall s per seed | load |",
              "|---|---|---|---|---|---|---|"]
    for row in results["curve"]:
        lines.append(f"| {row['n_seeds']} | {row['wall_s']:.0f} | {row['cpu_s']:.0f} | "
                     f"{row['env_steps']:,} | {row['steps_per_s']:.0f} | "
                     f"{row['wall_s'] / row['n_seeds']:.1f} | {row['load_before']:.1f} |")
    lines += ["", "![wall time against seeds](speed.png)", ""]
    return "\n".join(lines)


def plot(curve: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    seeds = [row["n_seeds"] for row in curve]
    figure, axis = plt.subplots(figsize=(6, 4))
    axis.plot(seeds, [row["wall_s"] for row in curve], "o-", label="one population")
    one = curve[0]["wall_s"] / curve[0]["n_seeds"]
    axis.plot(seeds, [one * n for n in seeds], "--", label="N × the one-seed run (one by one)")
    axis.set_xlabel("seeds")
    axis.set_ylabel("wall time (s)")
    axis.set_title("KFDQN, CartPole-v0: N seeds in one process")
    axis.legend()
    axis.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--curve-episodes", type=int, default=100)
    parser.add_argument("--curve", default="1,2,5,10,20,50")
    parser.add_argument("--out", type=Path,
                        default=ROOT / "benchmarks" / "results" / "population")
    args = parser.parse_args()
    import gymnasium
    import torch

    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                            capture_output=True, text=True, check=False).stdout.strip()
    results: dict = {
        "command": "python benchmarks/population_speed.py " + " ".join(sys.argv[1:]),
        "commit": commit, "machine": f"{os.cpu_count()} CPUs, {platform.platform()}",
        "versions": f"python {platform.python_version()}, torch {torch.__version__}, "
                    f"gymnasium {gymnasium.__version__}",
        "curve_episodes": args.curve_episodes, "runs": [], "ratios": [], "curve": []}
    args.out.mkdir(parents=True, exist_ok=True)

    def save() -> None:
        (args.out / "speed.json").write_text(json.dumps(results, indent=2) + "\n")
        (args.out / "speed.md").write_text(render(results))

    with tempfile.TemporaryDirectory() as work_dir:
        work = Path(work_dir)
        by_kind = {}
        for algo in ("kfdqn", "dqn"):
            for seeds in (None, "0-9"):
                row = train(algo, args.episodes, seeds, work)
                results["runs"].append(row)
                by_kind[algo, seeds] = row
                save()
        for algo in ("kfdqn", "dqn"):
            single, population = by_kind[algo, None], by_kind[algo, "0-9"]
            results["ratios"] += [
                (f"{algo}: wall of 10 seeds / wall of one", population["wall_s"] / single["wall_s"],
                 "≤ 2.5"),
                (f"{algo}: CPU of 10 seeds / CPU of one", population["cpu_s"] / single["cpu_s"],
                 "(the same, free of waiting)"),
                (f"{algo}: aggregate env steps/s, 10 seeds / one",
                 population["steps_per_s"] / single["steps_per_s"], "≥ 4"),
            ]
        results["ratios"].append(
            ("single-seed KFDQN env steps/s / single-seed DQN's",
             by_kind["kfdqn", None]["steps_per_s"] / by_kind["dqn", None]["steps_per_s"], "≥ 1.0"))
        save()
        for n in (int(text) for text in args.curve.split(",")):
            results["curve"].append(train("kfdqn", args.curve_episodes, str(n), work))
            save()
    plot(results["curve"], args.out / "speed.png")
    save()
    print(args.out / "speed.md")


if __name__ == "__main__":
    main()
