#!/usr/bin/env bash
# How far MountainCar's knowledge may move, and how much the agent follows it: the
# validation sweep behind the shipped setting (rules/mountaincar.kfr with `large` 20,
# knowledge_learning_rate 5e-5). Each candidate is KFDQN on seeds 100-103, which no
# reported run uses (test seeds 10100-10103), plus the rules alone on the same seeds.
# The score, fixed before the sweep: the median over seeds of the test mean return.
# Writes OUT/<candidate>/ (a standard bench report each) and OUT/sweep.md.
#
#   benchmarks/mountaincar_knowledge.sh        # OUT = benchmarks/results/MountainCar-v0-knowledge
#   SEEDS=1 EPISODES=60 TEST_EPISODES=20 OUT=/tmp/smoke benchmarks/mountaincar_knowledge.sh
set -euo pipefail
cd "$(dirname "$0")/.."

source benchmarks/_kfdqn.sh

out="${OUT:-benchmarks/results/MountainCar-v0-knowledge}"
mkdir -p "$out"
# `large` variants of the shipped rules: only the output value differs.
for large in 10 3; do
  sed "s/large = 20.0/large = $large.0/" rules/mountaincar.kfr > "$out/rules-large$large.kfr"
  grep -q "large = $large.0" "$out/rules-large$large.kfr"
done

# name | rules | algo | --set values (space-separated)
candidates=(
  "knowledge|rules/mountaincar.kfr|knowledge|"
  "lr2e-3|rules/mountaincar.kfr|kfdqn|knowledge_learning_rate=2e-3"
  "lr2e-4|rules/mountaincar.kfr|kfdqn|knowledge_learning_rate=2e-4"
  "lr5e-5|rules/mountaincar.kfr|kfdqn|knowledge_learning_rate=5e-5"
  "lr1e-5|rules/mountaincar.kfr|kfdqn|knowledge_learning_rate=1e-5"
  "no-update|rules/mountaincar.kfr|kfdqn-no-update|"
  "large10-lr2e-4|$out/rules-large10.kfr|kfdqn|knowledge_learning_rate=2e-4"
  "large3-lr2e-4|$out/rules-large3.kfr|kfdqn|knowledge_learning_rate=2e-4"
)
episodes=()
[ -n "${EPISODES:-}" ] && episodes=(--episodes "$EPISODES")
for candidate in "${candidates[@]}"; do
  IFS="|" read -r name rules algo sets <<< "$candidate"
  set_flags=()
  for value in $sets; do set_flags+=(--set "$value"); done
  "${KFDQN[@]}" bench --env MountainCar-v0 --rules "$rules" --algos "$algo" \
    --seeds "${SEEDS:-4}" --first-seed 100 "${episodes[@]}" \
    --test-episodes "${TEST_EPISODES:-500}" --workers "${WORKERS:-2}" --quiet \
    "${set_flags[@]}" --out "$out/$name"
done

"${PYTHON:-.venv/bin/python}" - "$out" "${candidates[@]}" <<'EOF'
"""sweep.md and sweep.png: each candidate's test mean return and success per seed, and
the score."""
import json
import statistics
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from kfdqn.atomic import atomic_open, atomic_write_text

out, candidates = Path(sys.argv[1]), sys.argv[2:]
lines = ["# MountainCar-v0: the knowledge's step size and weight, on validation seeds", "",
         "Made by `benchmarks/mountaincar_knowledge.sh`. KFDQN, 500 episodes, seeds "
         "100-103; test: 500 greedy episodes on seeds 10100-10103. Score: the median "
         "over seeds of the test mean return (higher is better).", "",
         "| candidate | algorithm | rules | --set | score | test mean return per seed | "
         "test success per seed |", "|---|---|---|---|---|---|---|"]
names, per_seed = [], []
for candidate in candidates:
    name, rules, algo, sets = candidate.split("|")
    runs = json.loads((out / name / "results.json").read_text())["runs"]
    runs = sorted((r for r in runs if r["status"] == "done"), key=lambda r: r["seed"])
    returns = [r["figures"]["test_mean_return"] for r in runs]
    success = [r["figures"]["test_success_rate"] for r in runs]
    names.append(name)
    per_seed.append(returns)
    lines.append(
        f"| {name} | {algo} | {Path(rules).name} | {sets or '–'} | "
        f"{statistics.median(returns):.1f} | " + ", ".join(f"{v:.1f}" for v in returns)
        + " | " + ", ".join(f"{v:.1%}" for v in success) + " |")
lines += ["", "![test mean return per seed and candidate](sweep.png)"]
atomic_write_text(out / "sweep.md", "\n".join(lines) + "\n")

figure, axes = plt.subplots(figsize=(8, 4), dpi=100)
for row, returns in enumerate(per_seed):
    axes.scatter(returns, [row] * len(returns), color="tab:blue", alpha=0.6)
    axes.scatter([statistics.median(returns)], [row], color="black", marker="|", s=400)
axes.axvline(-110, color="tab:red", linestyle="--", label="issue floor (−110)")
axes.set_yticks(range(len(names)), names)
axes.invert_yaxis()
axes.set_xlabel("test mean return (dots: seeds 100-103; bar: median)")
axes.legend(loc="upper left")
figure.tight_layout()
with atomic_open(out / "sweep.png", "wb") as handle:
    figure.savefig(handle, format="png")
print(out / "sweep.md")
EOF
