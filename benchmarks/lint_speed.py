"""How fast is `kfdqn lint`? Wall-clock of the real command, in fresh processes.

    .venv/bin/python benchmarks/lint_speed.py [--repeats 7] [--out FILE]
    .venv/bin/python benchmarks/lint_speed.py --interleave BEFORE_CHECKOUT [--runs 11] --out FILE

Cases:
- `rules/cartpole.kfr` (16 rules), target: well under 1 s;
- a generated 10,000-rule file shaped like the CartPole rules (4 inputs × 11 gaussian
  sets, 10,000 distinct rules of four conditions each, 3 actions, a comment every 100
  rules; one file per seed), target: under 2 s.

Each case runs the installed console script when there is one beside this Python
(`bin/kfdqn`), else `python -c 'from kfdqn.cli.app import run; run()'`, `--repeats`
times from a temporary working directory; the file reports the median, min and max,
the Python / Lark versions, the machine's CPU count, and whether torch was imported by
lint (it must not be). It also records the lint process's CPU time (user + system) and
the machine's load average: on a shared, busy machine the wall-clock time is mostly
waiting for a CPU, so read the CPU figures and the load alongside it.

`--interleave BEFORE_CHECKOUT` compares two checkouts under the same load instead:
`--runs` rounds, each one run of the older checkout (given through PYTHONPATH) and one
of this one, in an order that alternates from round to round, on the seed-0 file and
on `rules/cartpole.kfr`; the file gets every run's CPU and wall time, the medians and
interquartile ranges, and the load average after each round.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import random
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
N_INPUTS = 4  # rules shaped like the shipped CartPole ones: one condition per input
SET_NAMES = [f"s{k}" for k in range(11)]  # 11**4 = 14,641 distinct conditions


def big_rule_file(n_rules: int = 10_000, seed: int = 0) -> str:
    """A valid file of `n_rules` rules with distinct conditions (deterministic)."""
    rng = random.Random(seed)
    lines = ["# A generated file for the lint speed benchmark.", "knowledge big", ""]
    for i in range(N_INPUTS):
        lines.append(f"input x{i} = obs[{i}] in [-5.0, 5.0] {{")
        for k, name in enumerate(SET_NAMES):
            lines.append(f"    {name} = gaussian({-5.0 + k:.1f}, 0.6)")
        lines += ["}", ""]
    lines += ["action a0 = 0", "action a1 = 1", "action a2 = 2", ""]
    lines += ["output {", "    small = 0.0", "    large = 1.0", "    default small", "}", ""]
    combos = list(itertools.product(range(len(SET_NAMES)), repeat=N_INPUTS))
    rng.shuffle(combos)
    for r, combo in enumerate(combos[:n_rules]):
        if r % 100 == 0:
            lines.append(f"# rules {r} to {r + 99}")
        cond = " AND ".join(f"x{i} IS {SET_NAMES[k]}" for i, k in enumerate(combo))
        action = f"a{sum(combo) % 3}"
        lines.append(f"rule r{r}: IF {cond} THEN {action} IS large")
    return "\n".join(lines) + "\n"


def lint_command() -> list[str]:
    script = Path(sys.executable).parent / "kfdqn"
    if script.exists():
        return [str(script), "lint"]
    return [sys.executable, "-c", "from kfdqn.cli.app import run; run()", "lint"]


def time_lint(path: Path, repeats: int, cwd: Path) -> dict:
    cmd = lint_command() + [str(path)]
    env = dict(os.environ)
    env.setdefault("PYTHONPATH", str(ROOT))
    times = []
    cpu = []
    for _ in range(repeats):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        done = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
        times.append(time.perf_counter() - start)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
        if done.returncode != 0:  # both files are clean: anything else is a broken run
            raise SystemExit(f"lint exited {done.returncode}: {done.stderr[-2000:]}")
    return {
        "command": " ".join(cmd),
        "exit_code": done.returncode,
        "median_s": round(statistics.median(times), 4),
        "min_s": round(min(times), 4),
        "max_s": round(max(times), 4),
        "runs_s": [round(t, 4) for t in times],
        # CPU time (user + system) of the lint process: what the work costs, apart
        # from waiting for a CPU on a busy machine
        "cpu_median_s": round(statistics.median(cpu), 4),
        "cpu_min_s": round(min(cpu), 4),
        "cpu_max_s": round(max(cpu), 4),
    }


def run_once(path: Path, cwd: Path, pythonpath: Path) -> dict:
    """One lint of `path` with the kfdqn of `pythonpath`: its CPU and wall time."""
    env = {**os.environ, "PYTHONPATH": str(pythonpath)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(lint_command() + [str(path)], cwd=cwd, env=env, capture_output=True,
                          text=True)  # fmt: skip
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"lint ({pythonpath}) exited {done.returncode}: {done.stderr[-2000:]}")
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return {"cpu_s": round(cpu, 4), "wall_s": round(wall, 4)}


def spread(runs: list[dict]) -> dict:
    cpu = [r["cpu_s"] for r in runs]
    q1, _, q3 = statistics.quantiles(cpu, n=4)
    return {
        "n": len(runs),
        "cpu_median_s": round(statistics.median(cpu), 4),
        "cpu_iqr_s": [round(q1, 4), round(q3, 4)],
        "cpu_min_s": round(min(cpu), 4),
        "wall_median_s": round(statistics.median(r["wall_s"] for r in runs), 4),
        "runs": runs,
    }


def commit_of(checkout: Path) -> str:
    done = subprocess.run(["git", "-C", str(checkout), "rev-parse", "--short", "HEAD"],
                          capture_output=True, text=True)  # fmt: skip
    return done.stdout.strip() or "unknown"


def interleave(before: Path, runs: int, n_rules: int, cwd: Path) -> dict:
    """`runs` alternating rounds of the checkout `before` and this one (see the module
    doc)."""
    big = cwd / "big_0.kfr"
    big.write_text(big_rule_file(n_rules, 0), encoding="utf-8")
    cases = {f"generated_{n_rules}_rules_seed_0": big, "cartpole": ROOT / "rules" / "cartpole.kfr"}
    checkouts = {"before": before, "after": ROOT}
    for checkout in checkouts.values():  # fills each grammar's cache, untimed
        run_once(cases["cartpole"], cwd, checkout)
    timed: dict[str, dict[str, list[dict]]] = {c: {k: [] for k in checkouts} for c in cases}
    loads = [round(os.getloadavg()[0], 2)]
    for i in range(runs):
        order = list(checkouts.items()) if i % 2 == 0 else list(checkouts.items())[::-1]
        for case, path in cases.items():
            for which, checkout in order:
                timed[case][which].append(run_once(path, cwd, checkout))
        loads.append(round(os.getloadavg()[0], 2))
    return {
        "what": "kfdqn lint, one process per run, the two checkouts alternating (the order "
                "swapped every round); CPU = user + system time of the lint process",
        "before": {"checkout": str(before), "commit": commit_of(before)},
        "after": {"checkout": str(ROOT), "commit": commit_of(ROOT)},
        "command": "PYTHONPATH=<checkout> " + " ".join(lint_command()) + " FILE",
        "file_generated": f"benchmarks/lint_speed.py big_rule_file({n_rules}, seed=0)",
        "cases": {case: {k: spread(v) for k, v in by.items()} for case, by in timed.items()},
        "load_average_1min_per_round": loads,
    }


def torch_imported_by_lint(cwd: Path) -> bool:
    probe = (
        "import sys\n"
        "from kfdqn.cli.app import main\n"
        f"main(['lint', {str(ROOT / 'rules' / 'cartpole.kfr')!r}])\n"
        "print('torch' in sys.modules)\n"
    )
    env = dict(os.environ)
    env.setdefault("PYTHONPATH", str(ROOT))
    out = subprocess.run(
        [sys.executable, "-c", probe], cwd=cwd, env=env, capture_output=True, text=True
    )
    return out.stdout.strip().endswith("True")


def environment(lark_version: str) -> dict:
    return {
        # Without cached bytecode every run compiles kfdqn's modules again (an
        # installed package has its .pyc files): that is part of what is timed.
        "python_dont_write_bytecode": bool(os.environ.get("PYTHONDONTWRITEBYTECODE")),
        "python": platform.python_version(),
        "lark": lark_version,
        "cpus": os.cpu_count(),
        "machine": platform.machine(),
        "when": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--rules", type=int, default=10_000)
    parser.add_argument(
        "--seeds", type=int, nargs="+", default=[0, 1, 2], help="one generated file per seed"
    )
    parser.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks" / "results" / "lint_speed.json"
    )
    parser.add_argument("--interleave", type=Path, metavar="BEFORE_CHECKOUT",
                        help="compare with this older checkout, runs alternating")  # fmt: skip
    parser.add_argument("--runs", type=int, default=11, help="rounds of --interleave")
    args = parser.parse_args()
    import lark

    with tempfile.TemporaryDirectory() as tmp:
        cwd = Path(tmp)
        if args.interleave is not None:
            results = interleave(args.interleave.resolve(), args.runs, args.rules, cwd)
            results.update(environment(lark.__version__))
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
            print(json.dumps({c: {k: {f: v[f] for f in ("cpu_median_s", "cpu_iqr_s")}
                                  for k, v in by.items()}
                              for c, by in results["cases"].items()}, indent=2))  # fmt: skip
            return
        # One untimed run first: it fills the per-user grammar cache a real user has
        # (with the PYTHONPATH the timed runs use, so an older checkout given through
        # PYTHONPATH has its own grammar's cache filled too).
        warm = lint_command() + [str(ROOT / "rules" / "cartpole.kfr")]
        env = dict(os.environ)
        env.setdefault("PYTHONPATH", str(ROOT))
        subprocess.run(warm, cwd=cwd, capture_output=True, env=env)
        load_before = os.getloadavg()
        generated = {}
        for seed in args.seeds:
            big = cwd / f"big_{seed}.kfr"
            big.write_text(big_rule_file(args.rules, seed), encoding="utf-8")
            generated[f"seed_{seed}"] = {
                **time_lint(big, args.repeats, cwd),
                "bytes": big.stat().st_size,
            }
        medians = [g["median_s"] for g in generated.values()]
        cpu_medians = [g["cpu_median_s"] for g in generated.values()]
        results = {
            "cartpole": time_lint(ROOT / "rules" / "cartpole.kfr", args.repeats, cwd),
            f"generated_{args.rules}_rules": {
                "seeds": args.seeds,
                "median_of_medians_s": round(statistics.median(medians), 4),
                "cpu_median_of_medians_s": round(statistics.median(cpu_medians), 4),
                "per_seed": generated,
            },
            "repeats": args.repeats,
            "torch_imported_by_lint": torch_imported_by_lint(cwd),
            "load_average_1min_before_after": [
                round(load_before[0], 2),
                round(os.getloadavg()[0], 2),
            ],
            **environment(lark.__version__),
        }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
