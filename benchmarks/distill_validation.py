"""How distill's settings were chosen: the variants tried on the validation runs (seed
1000 and up, never a reported seed), each a change from the final defaults, with the
held-out fidelity, the distilled rules' greedy return and the rule count.

    .venv/bin/python benchmarks/distill_validation.py \\
        runs/distill/CartPole-v1-partial/s1000/first runs/distill/CartPole-v1-wrong/s1000/first \\
        --out benchmarks/results/distill/validation.md

Every variant runs with --new-inputs and at most 14 new rules, as the benchmark does.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from kfdqn.atomic import atomic_write_text
from kfdqn.distill import DistillSettings, distill

FIRST = {"new_input_sets": 3, "buffer_share": 0.5, "min_gain": 0.002, "gather_episodes": 10,
         "heldout_episodes": 5, "min_agreement": 0.0, "check_episodes": 0}
"""The settings of the first version, before any choice on validation runs."""

VARIANTS: dict[str, dict] = {
    "final defaults": {},
    "first version": FIRST,
    "3 sets per suggested input": {"new_input_sets": 3},
    "half the states from the buffer": {"buffer_share": 0.5},
    "no buffer states": {"buffer_share": 0.0},
    "min gain 0.2 %": {"min_gain": 0.002},
    "rule weights 0.5, 1, 2": {"weights": (0.5, 1.0, 2.0)},
    "up to 3 conditions": {"max_length": 3},
    "no agreement floor": {"min_agreement": 0.0},
    "10 gathering roll-outs": {"gather_episodes": 10},
    "5 held-out roll-outs": {"heldout_episodes": 5},
    "no cut (no check roll-outs)": {"check_episodes": 0},
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--variants", default="", help="comma-separated names (default: all)")
    args = parser.parse_args()
    chosen = [v for v in args.variants.split(",") if v] or list(VARIANTS)
    base = DistillSettings(new_inputs=True, max_rules=14)
    lines = ["# kfdqn distill: the settings tried on validation runs", "",
             "Each row changes the final defaults as named (`first version`: the settings "
             "before any choice). Fidelity on the held-out states of that row's own "
             "held-out roll-outs; return: mean of 10 greedy episodes of the distilled rules "
             "alone (seeds 9000000-9000009). Made by `benchmarks/distill_validation.py`.", "",
             "| run | variant | fidelity | distilled alone | new rules | seconds |",
             "|---|---|---|---|---|---|"]
    raw = []
    for run in args.runs:
        for name in chosen:
            change = VARIANTS[name]
            report = distill(run, replace(base, **change)).report
            row = {"run": str(run), "variant": name, "fidelity": report["fidelity"]["distilled"],
                   "distilled": report["returns"]["distilled"]["mean"],
                   "new_rules": report["rules"]["new"], "seconds": report["seconds"]}
            raw.append(row)
            lines.append(f"| {run.parent.parent.name}/{run.parent.name} | {name} | "
                         f"{100 * row['fidelity']:.1f} % | {row['distilled']:.1f} | "
                         f"{row['new_rules']} | {row['seconds']:.1f} |")
            print(lines[-1], flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, "\n".join(lines) + "\n")
    atomic_write_text(args.out.with_suffix(".json"), json.dumps(raw, indent=2) + "\n")


if __name__ == "__main__":
    main()
