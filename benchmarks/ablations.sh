#!/usr/bin/env bash
# The paper's ablations (Figs. 12, 13, 21, 22): KFDQN without HYAS, without HYL,
# without the knowledge update and without pretraining, beside KFDQN and DQN, on
# CartPole-v0 and MountainCar-v0. Same settings as classic_control.sh, and the same
# output dirs: KFDQN and DQN runs already done there are reused, not rerun.
#
#   benchmarks/ablations.sh
set -euo pipefail
cd "$(dirname "$0")/.."

SEEDS="${SEEDS:-10}"
EPISODES="${EPISODES:-500}"
TEST_EPISODES="${TEST_EPISODES:-500}"
WORKERS="${WORKERS:-2}"
BACKEND="${BACKEND:-local}"
ENVS=("$@")
[ ${#ENVS[@]} -eq 0 ] && ENVS=(CartPole-v0 MountainCar-v0)

source benchmarks/_kfdqn.sh

for env in "${ENVS[@]}"; do
  case "$env" in
    CartPole-v0) rules=rules/cartpole.kfr ;;
    MountainCar-v0) rules=rules/mountaincar.kfr ;;
    *) echo "no shipped rules for $env" >&2; exit 2 ;;
  esac
  "${KFDQN[@]}" bench --env "$env" --rules "$rules" \
    --algos kfdqn,dqn,double-dqn,dueling-dqn,knowledge --ablations \
    --seeds "$SEEDS" --episodes "$EPISODES" --test-episodes "$TEST_EPISODES" \
    --workers "$WORKERS" --backend "$BACKEND" --out "${OUT_ROOT:-benchmarks/results}/$env"
done
