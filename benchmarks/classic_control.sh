#!/usr/bin/env bash
# The paper's classic-control comparison (sections 5.2-5.4): CartPole-v0 and
# MountainCar-v0, KFDQN against DQN, Double DQN, Dueling DQN and the rules alone,
# 500 training episodes, 10 seeds, greedy test episodes per run on unseen seeds (100 on
# CartPole-v0, where every tested run of every learner scores 200; 500 on MountainCar-v0,
# as the paper's test).
#
#   benchmarks/classic_control.sh            # both envs
#   SEEDS=2 EPISODES=30 OUT_ROOT=/tmp/smoke benchmarks/classic_control.sh CartPole-v0  # smoke
#
# The paper's CartPole figures also show REINFORCE and Actor-Critic; add them with
#   ALGOS=kfdqn,dqn,double-dqn,dueling-dqn,reinforce,actor-critic,knowledge
#
# Results: benchmarks/results/<env>/results.md, results.json and PNG figures; then
# `benchmarks/make_results.py` writes benchmarks/RESULTS.md beside the paper's numbers.
# Rerunning the same command resumes: finished runs are skipped, unfinished ones
# continue from their last checkpoint.
#
# Cost: 2 envs x 4 learners x 10 seeds = 80 training runs of up to 100,000 env steps
# each. At the ~200-1,000 env steps/s a run gets on one core, that is several hours
# with WORKERS=2; raise WORKERS on a bigger machine or use BACKEND=ray ADDRESS=...
set -euo pipefail
cd "$(dirname "$0")/.."

SEEDS="${SEEDS:-10}"
EPISODES="${EPISODES:-500}"
WORKERS="${WORKERS:-2}"
BACKEND="${BACKEND:-local}"
ALGOS="${ALGOS:-kfdqn,dqn,double-dqn,dueling-dqn,knowledge}"
ENVS=("$@")
[ ${#ENVS[@]} -eq 0 ] && ENVS=(CartPole-v0 MountainCar-v0)

source benchmarks/_kfdqn.sh

for env in "${ENVS[@]}"; do
  case "$env" in
    CartPole-v0) rules=rules/cartpole.kfr; test_episodes="${TEST_EPISODES:-100}" ;;
    MountainCar-v0) rules=rules/mountaincar.kfr; test_episodes="${TEST_EPISODES:-500}" ;;
    *) echo "no shipped rules for $env" >&2; exit 2 ;;
  esac
  extra=()
  [ -n "${ADDRESS:-}" ] && extra+=(--address "$ADDRESS")
  # BENCH_FLAGS: more `kfdqn bench` flags (benchmarks/ablations.sh passes --ablations).
  read -ra flags <<< "${BENCH_FLAGS:-}"
  extra+=("${flags[@]}")
  "${KFDQN[@]}" bench --env "$env" --rules "$rules" --algos "$ALGOS" \
    --seeds "$SEEDS" --episodes "$EPISODES" --test-episodes "$test_episodes" \
    --workers "$WORKERS" --backend "$BACKEND" "${extra[@]}" \
    --out "${OUT_ROOT:-benchmarks/results}/$env${OUT_SUFFIX:-}"
done
