#!/usr/bin/env bash
# The paper's robot tasks (section 5.5): robot-goal (Env1, 500 episodes) and
# robot-obstacle (Env2, 1000 episodes), KFDQN against DQN, Double DQN, Dueling DQN and
# the rules alone; success rate over 50-episode windows, episodes and seconds until it
# first reaches 75 %. At least 3 seeds (default 3; the runs are long).
#
#   benchmarks/robot.sh                  # both envs
#   SEEDS=5 benchmarks/robot.sh robot-goal
#   SEEDS=5 EPISODES=200 OUT_ROOT=/tmp/r benchmarks/robot.sh robot-goal   # results/robot-goal-200
set -euo pipefail
cd "$(dirname "$0")/.."

SEEDS="${SEEDS:-3}"
TEST_EPISODES="${TEST_EPISODES:-100}"
WORKERS="${WORKERS:-2}"
BACKEND="${BACKEND:-local}"
ALGOS="${ALGOS:-kfdqn,dqn,double-dqn,dueling-dqn,knowledge}"
ENVS=("$@")
[ ${#ENVS[@]} -eq 0 ] && ENVS=(robot-goal robot-obstacle)

source benchmarks/_kfdqn.sh

for env in "${ENVS[@]}"; do
  case "$env" in
    robot-goal) rules=rules/goal.kfr ;;
    robot-obstacle) rules=rules/obstacle.kfr ;;
    *) echo "no shipped rules for $env" >&2; exit 2 ;;
  esac
  # Episodes: EPISODES, else the config's defaults (500 for robot-goal, 1000 for
  # robot-obstacle).
  episodes=()
  [ -n "${EPISODES:-}" ] && episodes=(--episodes "$EPISODES")
  "${KFDQN[@]}" bench --env "$env" --rules "$rules" --algos "$ALGOS" \
    --seeds "$SEEDS" --test-episodes "$TEST_EPISODES" "${episodes[@]}" \
    --workers "$WORKERS" --backend "$BACKEND" --out "${OUT_ROOT:-benchmarks/results}/$env"
done
