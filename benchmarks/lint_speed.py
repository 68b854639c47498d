"""How fast is `kfdqn lint`? Wall-clock of the real command, in fresh processes.

    .venv/bin/python benchmarks/lint_speed.py [--repeats 7] [--out FILE]

Cases:
- `rules/cartpole.kfr` (16 rules), target: well under 1 s;
- a generated 10,000-rule file (5 inputs × 7 sets, 10,000 distinct conditions of five
  conditions each, 3 actions, comments), target: under 2 s.

Each case runs the installed console script when there is one beside this Python
(`bin/kfdqn`), else `python -c 'from kfdqn.cli.app import run; run()'`, `--repeats`
times from a temporary working directory; the file reports the median, min and max,
the Python / Lark versions, the machine's CPU count, and whether torch was imported by
lint (it must not be). Timings on a shared machine vary: read the spread, not just the median.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import random
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SET_NAMES = ["nl", "nm", "ns", "ze", "ps", "pm", "pl"]


def big_rule_file(n_rules: int = 10_000, seed: int = 0) -> str:
    """A valid file of `n_rules` rules with distinct conditions (deterministic)."""
    rng = random.Random(seed)
    lines = ["# A generated file for the lint speed benchmark.", "knowledge big", ""]
    for i in range(5):
        lines.append(f"input x{i} = obs[{i}] in [-3.0, 3.0] {{")
        for k, name in enumerate(SET_NAMES):
            lines.append(f"    {name} = gaussian({-3.0 + k:.1f}, 0.6)")
        lines += ["}", ""]
    lines += ["action a0 = 0", "action a1 = 1", "action a2 = 2", ""]
    lines += ["output {", "    small = 0.0", "    large = 1.0", "    default small", "}", ""]
    combos = list(itertools.product(range(len(SET_NAMES)), repeat=5))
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
    for _ in range(repeats):
        start = time.perf_counter()
        done = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
        times.append(time.perf_counter() - start)
        if done.returncode not in (0, 1):
            raise SystemExit(f"lint failed ({done.returncode}): {done.stderr[-2000:]}")
    return {
        "command": " ".join(cmd),
        "exit_code": done.returncode,
        "median_s": round(statistics.median(times), 4),
        "min_s": round(min(times), 4),
        "max_s": round(max(times), 4),
        "runs_s": [round(t, 4) for t in times],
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--rules", type=int, default=10_000)
    parser.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks" / "results" / "lint_speed.json"
    )
    args = parser.parse_args()
    import lark

    with tempfile.TemporaryDirectory() as tmp:
        cwd = Path(tmp)
        big = cwd / "big.kfr"
        big.write_text(big_rule_file(args.rules), encoding="utf-8")
        # One untimed run first: it fills the per-user grammar cache a real user has.
        subprocess.run(
            lint_command() + [str(ROOT / "rules" / "cartpole.kfr")],
            cwd=cwd,
            capture_output=True,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
        )
        results = {
            "cartpole": time_lint(ROOT / "rules" / "cartpole.kfr", args.repeats, cwd),
            f"generated_{args.rules}_rules": time_lint(big, args.repeats, cwd),
            "big_file_bytes": big.stat().st_size,
            "torch_imported_by_lint": torch_imported_by_lint(cwd),
            "python": platform.python_version(),
            "lark": lark.__version__,
            "cpus": os.cpu_count(),
            "machine": platform.machine(),
            "when": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
