"""Does a population learn as its seeds learn one per process? (issue 16, "same learning")

    .venv/bin/python benchmarks/population_learning.py [--seeds 0-9] [--episodes 500]
        [--envs CartPole-v0,MountainCar-v0] [--algos kfdqn,dqn] [--out DIR]

For every env and algorithm, the same seeds are trained twice with the paper's
settings (`default_config`, the shipped rules for KFDQN): once as one population
(`kfdqn train --seeds`, one process) and once one `kfdqn train --seed K` process per
seed. The table gives, per figure of the paper (kfdqn.metrics.summary), the median
and IQR over seeds of both, and whether the population's median lies inside the
one-per-process IQR. The two are not the same numbers: the population's batched
kernels round differently from a single run's, so a seed's trajectory leaves its
single run's after the first updates; what must agree is the distribution.

Runs already finished in DIR are kept (the script can be stopped and run again).
Writes DIR/results.md, DIR/results.json and DIR/raw/ (each run's gzipped
metrics.jsonl, config.toml and summary.json; checkpoints are not kept).
"""

from __future__ import annotations

import argparse
import gzip
import json
import platform
import shutil
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from kfdqn.config import default_config, parse_seeds  # noqa: E402
from kfdqn.metrics.aggregate import spread  # noqa: E402
from kfdqn.metrics.log import load_metrics  # noqa: E402
from kfdqn.metrics.presets import spec_for  # noqa: E402
from kfdqn.metrics.summary import training_figures  # noqa: E402

RULES = {"CartPole-v0": ROOT / "rules" / "cartpole.kfr",
         "MountainCar-v0": ROOT / "rules" / "mountaincar.kfr"}
KEEP = ("metrics.jsonl", "config.toml", "summary.json")
SPEED = ("wall_time", "env_steps_per_s")  # speed: benchmarks/population_speed.py


def _commit() -> str:
    result = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                            capture_output=True, text=True, check=False)
    dirty = subprocess.run(["git", "status", "--porcelain", "kfdqn"], cwd=ROOT,
                           capture_output=True, text=True, check=False).stdout.strip()
    return result.stdout.strip() + ("+changes" if dirty else "")


def _kfdqn(*args: str) -> list[str]:
    return [sys.executable, "-c", "from kfdqn.cli.app import run; run()", *args]


def _train_args(env: str, algo: str, episodes: int) -> list[str]:
    args = ["train", "--env", env, "--algo", algo, "--episodes", str(episodes), "-q"]
    if algo == "kfdqn":
        args += ["--rules", str(RULES[env])]
    return args


def _run(command: list[str]) -> float:
    started = time.perf_counter()
    done = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                          text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{done.stderr}")
    return time.perf_counter() - started


def _pack(run_dir: Path, raw_dir: Path) -> None:
    """Keep the run's raw data (metrics gzipped), drop its checkpoint."""
    raw_dir.mkdir(parents=True, exist_ok=True)
    for name in KEEP:
        source = run_dir / name
        if name == "metrics.jsonl":
            with open(source, "rb") as handle, gzip.open(raw_dir / f"{name}.gz", "wb") as out:
                shutil.copyfileobj(handle, out)
        else:
            shutil.copyfile(source, raw_dir / name)


def _log(raw_dir: Path) -> list[dict]:
    plain = raw_dir / "metrics.jsonl"
    with gzip.open(raw_dir / "metrics.jsonl.gz", "rt") as handle:
        plain.write_text(handle.read())
    try:
        return load_metrics(plain)
    finally:
        plain.unlink()


def train_both(env: str, algo: str, seeds: list[int], episodes: int, work: Path,
               raw: Path) -> dict[str, float]:
    """Train the population and the single runs that are not in `raw` yet."""
    walls: dict[str, float] = {}
    population_raw = raw / "population"
    if not all((population_raw / f"seed-{seed}" / "summary.json").exists() for seed in seeds):
        out = work / "population"
        shutil.rmtree(out, ignore_errors=True)
        seed_text = f"{seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1)) \
            else ",".join(map(str, seeds))
        walls["population"] = _run(_kfdqn(*_train_args(env, algo, episodes),
                                          "--seeds", seed_text, "--out", str(out)))
        for seed in seeds:
            _pack(out / f"seed-{seed}", population_raw / f"seed-{seed}")
        shutil.rmtree(out)
    single_wall = 0.0
    for seed in seeds:
        seed_raw = raw / "single" / f"seed-{seed}"
        if (seed_raw / "summary.json").exists():
            continue
        out = work / f"single-{seed}"
        shutil.rmtree(out, ignore_errors=True)
        single_wall += _run(_kfdqn(*_train_args(env, algo, episodes), "--seed", str(seed),
                                   "--out", str(out)))
        _pack(out, seed_raw)
        shutil.rmtree(out)
    if single_wall:
        walls["single"] = single_wall
    return walls


def compare(env: str, algo: str, seeds: list[int], raw: Path) -> dict:
    spec = spec_for(env)
    figures = {kind: [training_figures(_log(raw / kind / f"seed-{seed}"), spec)
                      for seed in seeds] for kind in ("single", "population")}
    for seed in seeds:  # the same config, seed apart
        configs = [(raw / kind / f"seed-{seed}" / "config.toml").read_text()
                   for kind in ("single", "population")]
        if configs[0] != configs[1]:
            raise SystemExit(f"{env} {algo} seed {seed}: the two runs' config.toml differ")
    rows = []
    for key, value in figures["single"][0].items():
        if (not isinstance(value, int | float) or isinstance(value, bool)
                or key in SPEED):
            continue
        single = spread([run.get(key) for run in figures["single"]])
        population = spread([run.get(key) for run in figures["population"]])
        inside = (single.median is not None and population.median is not None
                  and single.q1 <= population.median <= single.q3)
        rows.append({"figure": key, "single": asdict(single),
                     "population": asdict(population), "inside_iqr": inside})
    return {"env": env, "algo": algo, "rows": rows}


def _number(value: float) -> str:
    return f"{value:,.0f}" if abs(value) >= 1000 else f"{value:.4g}"


def _cell(stats: dict) -> str:
    if stats["median"] is None:
        return "—"
    return (f"{_number(stats['median'])} [{_number(stats['q1'])}–"
            f"{_number(stats['q3'])}]")


def render(results: dict) -> str:
    lines = ["# A population learns as its seeds do one per process", "",
             f"Command: `{results['command']}`", "",
             f"- code: commit {results['commit']}; seeds {results['seeds']}; "
             f"{results['episodes']} episodes, the paper's settings (`default_config`), "
             "the shipped rules for KFDQN",
             f"- versions: {results['versions']}",
             "- cells: median [IQR] over seeds; *inside* = the population's median lies "
             "within the one-process-per-seed IQR",
             "- the two are different computations of the same algorithm (batched kernels "
             "round otherwise than a single run's), so seeds agree in distribution, not "
             "number for number", ""]
    for block in results["blocks"]:
        inside = sum(row["inside_iqr"] for row in block["rows"])
        lines += [f"## {block['algo']} on {block['env']} ({inside} of {len(block['rows'])} "
                  "figures inside)", "",
                  "| figure | one process per seed | one population | inside |",
                  "|---|---|---|---|"]
        for row in block["rows"]:
            lines.append(f"| {row['figure']} | {_cell(row['single'])} | "
                         f"{_cell(row['population'])} | {'yes' if row['inside_iqr'] else 'no'} |")
        walls = block.get("walls", {})
        if walls:
            lines += ["", "Wall time of this invocation: " + ", ".join(
                f"{kind} {seconds:.0f} s" for kind, seconds in walls.items())]
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-9")
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--envs", default="CartPole-v0,MountainCar-v0")
    parser.add_argument("--algos", default="kfdqn,dqn")
    parser.add_argument("--out", type=Path,
                        default=ROOT / "benchmarks" / "results" / "population" / "learning")
    parser.add_argument("--render", action="store_true",
                        help="only write DIR/results.md again from DIR/results.json")
    args = parser.parse_args()
    if args.render:
        (args.out / "results.md").write_text(
            render(json.loads((args.out / "results.json").read_text())))
        return
    seeds = parse_seeds(args.seeds)
    import gymnasium
    import torch

    results = {"command": "python benchmarks/population_learning.py " + " ".join(sys.argv[1:]),
               "commit": _commit(), "seeds": args.seeds, "episodes": args.episodes,
               "versions": f"python {platform.python_version()}, torch {torch.__version__}, "
                           f"gymnasium {gymnasium.__version__}", "blocks": []}
    work = args.out / "work"
    for env in args.envs.split(","):
        for algo in args.algos.split(","):
            default_config(env, algo).validate()
            raw = args.out / "raw" / env / algo
            walls = train_both(env, algo, seeds, args.episodes, work / env / algo, raw)
            block = compare(env, algo, seeds, raw)
            block["walls"] = walls
            results["blocks"].append(block)
            (args.out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
            (args.out / "results.md").write_text(render(results))
    shutil.rmtree(work, ignore_errors=True)
    print(args.out / "results.md")


if __name__ == "__main__":
    main()
