#!/usr/bin/env bash
# The paper's ablations (Figs. 12, 13, 21, 22): KFDQN without HYAS, without HYL,
# without the knowledge update and without pretraining, beside KFDQN itself, on
# CartPole-v0 and MountainCar-v0, 5 seeds. It is classic_control.sh with --ablations
# and ALGOS=kfdqn, writing to results/<env>-ablations (the baselines are in
# results/<env>). Copy results/<env>/runs/kfdqn-seed0…4 and jobs/kfdqn-seed0…4.json
# there first to reuse those KFDQN runs instead of training them again.
#
#   benchmarks/ablations.sh [CartPole-v0|MountainCar-v0]...
#
# Cost: 4 ablations x 5 seeds x 2 envs = 40 training runs of 1-4 minutes on one core.
set -euo pipefail
SEEDS="${SEEDS:-5}" ALGOS="${ALGOS:-kfdqn}" OUT_SUFFIX="${OUT_SUFFIX:--ablations}" \
  BENCH_FLAGS="--ablations ${BENCH_FLAGS:-}" exec "$(dirname "$0")/classic_control.sh" "$@"
