#!/usr/bin/env bash
# The paper's ablations (Figs. 12, 13, 21, 22): KFDQN without HYAS, without HYL,
# without the knowledge update and without pretraining, beside KFDQN, the baselines and
# the rules alone, on CartPole-v0 and MountainCar-v0. It is classic_control.sh with
# --ablations: same settings and the same output dirs, so the runs already done there
# are reused, not rerun.
#
#   benchmarks/ablations.sh [CartPole-v0|MountainCar-v0]...
set -euo pipefail
BENCH_FLAGS="--ablations ${BENCH_FLAGS:-}" exec "$(dirname "$0")/classic_control.sh" "$@"
