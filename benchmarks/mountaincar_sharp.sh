#!/usr/bin/env bash
# MountainCar-v0 with sharper rules (examples/mountaincar_sharp.kfr) and the knowledge
# anchor: KFDQN and the rules alone, 10 seeds, 500 episodes, 500 greedy test episodes
# per run on unseen seeds, as the classic bench. This is the one setting we found where
# KFDQN's median test return reaches the issue's -110; see
# benchmarks/results/MountainCar-v0/FINDINGS.md for what it costs.
#
#   benchmarks/mountaincar_sharp.sh
#   SEEDS=2 EPISODES=30 OUT_ROOT=/tmp/smoke benchmarks/mountaincar_sharp.sh   # smoke
set -euo pipefail
cd "$(dirname "$0")/.."

source benchmarks/_kfdqn.sh

episodes=()
[ -n "${EPISODES:-}" ] && episodes=(--episodes "$EPISODES")
"${KFDQN[@]}" bench --env MountainCar-v0 --rules examples/mountaincar_sharp.kfr \
  --algos kfdqn,knowledge --seeds "${SEEDS:-10}" "${episodes[@]}" \
  --test-episodes "${TEST_EPISODES:-500}" --set knowledge_anchor=10 \
  --workers "${WORKERS:-2}" --out "${OUT_ROOT:-benchmarks/results}/MountainCar-v0-sharp-rules"
