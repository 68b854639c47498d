"""How long does `export_text` take, and how faithful is it? In-process, after imports.

    .venv/bin/python benchmarks/export_speed.py [--repeats 3] [--seeds 0 1 2] [--out FILE]

Cases: `rules/cartpole.kfr` (16 rules, 8 gaussian sets) and the generated 10,000-rule
file of `benchmarks/lint_speed.py` (35 sets, 3 actions). For each seed every θ entry and
(with memberships) every membership parameter of the compiled module is moved by
0.05·N(0, 1), the module is exported `--repeats` times, and the exported text is
compiled again and evaluated against the moved module on 4096 random observations.
Reported per case: median / min / max seconds over all repeats and seeds, the largest
|score difference| seen, the seeds, the versions, the CPU count and the load average
(the machine is shared: read the load next to the times).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))


def run_case(text: str, n_actions: int, obs_dim: int, learn: bool, seeds, repeats) -> dict:
    import torch

    from kfdqn.dsl import loads
    from kfdqn.export import export_text
    from kfdqn.fuzzy import compile_knowledge

    times, worst = [], 0.0
    for seed in seeds:
        knowledge = compile_knowledge(loads(text), n_actions=n_actions, learn_memberships=learn)
        generator = torch.Generator().manual_seed(seed)
        with torch.no_grad():
            for p in knowledge.parameters():
                p.add_(0.05 * torch.randn(p.shape, generator=generator))
        for _ in range(repeats):
            start = time.perf_counter()
            result = export_text(text, knowledge)
            times.append(time.perf_counter() - start)
        reread = compile_knowledge(result.tree, n_actions=n_actions, learn_memberships=learn)
        obs_BD = torch.randn(4096, obs_dim, generator=generator)
        with torch.no_grad():
            worst = max(worst, float((reread(obs_BD) - knowledge(obs_BD)).abs().max()))
    return {
        "learn_memberships": learn,
        "median_s": round(statistics.median(times), 4),
        "min_s": round(min(times), 4),
        "max_s": round(max(times), 4),
        "runs": len(times),
        "max_abs_score_difference": worst,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", type=Path,
                        default=ROOT / "benchmarks" / "results" / "export_speed.json")
    args = parser.parse_args()
    import lark
    import torch
    from lint_speed import big_rule_file

    torch.set_num_threads(1)
    cartpole = (ROOT / "rules" / "cartpole.kfr").read_text(encoding="utf-8")
    big = big_rule_file(10_000, 0)
    load_before = os.getloadavg()
    cases = {}
    for name, text, n_actions, obs_dim in (("cartpole", cartpole, 2, 4),
                                           ("generated_10000_rules", big, 3, 5)):
        for learn in (False, True):
            key = f"{name}{'_learned_memberships' if learn else ''}"
            cases[key] = run_case(text, n_actions, obs_dim, learn, args.seeds, args.repeats)
            print(key, cases[key], file=sys.stderr)
    report = {
        "benchmark": "export_speed",
        "command": "python benchmarks/export_speed.py " + " ".join(sys.argv[1:]),
        "seeds": args.seeds,
        "repeats": args.repeats,
        "cases": cases,
        "python": platform.python_version(),
        "torch": torch.__version__,
        "lark": lark.__version__,
        "cpus": os.cpu_count(),
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    print(args.out)


if __name__ == "__main__":
    main()
