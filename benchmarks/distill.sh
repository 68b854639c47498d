#!/usr/bin/env bash
# kfdqn distill's benchmark (issue 20): train, distil, check the distilled file, play it,
# and train again from it. For each case and seed:
#
#   1. kfdqn train from the case's rule file                       -> RUN/first
#   2. kfdqn distill RUN/first [--new-inputs] --json               -> distilled-MODE.kfr,
#      then lint --strict, fmt round trip, diff against the original, and kfdqn play of
#      the distilled file on the seeds distill played (9000000 + i)
#   3. (CartPole cases) kfdqn train from distilled-new.kfr for half the episodes
#                                                                  -> RUN/second
#      and kfdqn eval of both trainings on the same test seeds (seed 1, 20 episodes)
#   4. benchmarks/distill_table.py writes the table and the raw data to RESULTS.
#
#   benchmarks/distill.sh                              # every case, seeds 0-4
#   CASES="CartPole-v1-partial" SEEDS="1000" OUT_ROOT=/tmp/dv RESULTS=/tmp/dv-results \
#     benchmarks/distill.sh                            # a validation seed
#   TRAIN_TREE=/path/to/checkout benchmarks/distill.sh # train and eval with another checkout's code
#   TOOL_TREE=/path/to/checkout ...                    # distill, lint, fmt, diff, play with another's
#
# Distill's settings are its defaults (chosen on seed 1000, see
# benchmarks/results/distill/README.md). Rerunning resumes: finished steps are skipped.
set -euo pipefail
cd "$(dirname "$0")/.."

SEEDS="${SEEDS:-0 1 2 3 4}"
CASES="${CASES:-CartPole-v1-partial CartPole-v1-wrong MountainCar-v0 robot-obstacle}"
OUT_ROOT="${OUT_ROOT:-runs/distill}"
RESULTS="${RESULTS:-benchmarks/results/distill}"
TEST_EPISODES="${TEST_EPISODES:-20}"
TRAIN_TREE="${TRAIN_TREE:-}"
TOOL_TREE="${TOOL_TREE:-}"
source benchmarks/_kfdqn.sh
tool() { PYTHONPATH="$TOOL_TREE" "${KFDQN[@]}" "$@"; }

rules_of() {
  case "$1" in
    CartPole-v1-partial) echo benchmarks/knowledge/CartPole-v1/partial.kfr ;;
    CartPole-v1-wrong) echo benchmarks/knowledge/CartPole-v1/wrong.kfr ;;
    MountainCar-v0) echo rules/mountaincar.kfr ;;
    robot-obstacle) echo rules/obstacle.kfr ;;
  esac
}
episodes_of() {  # the knowledge suite's episode counts
  case "$1" in robot-obstacle) echo 100 ;; *) echo 300 ;; esac
}
max_rules_of() {  # CartPole's files hold 2 rules: 14 new ones keep the file at 16
  case "$1" in CartPole-*) echo 14 ;; *) echo 16 ;; esac
}
modes_of() {  # MountainCar's file reads every observation value: nothing to suggest
  case "$1" in MountainCar-v0) echo plain ;; *) echo plain new ;; esac
}

train() {  # rules episodes seed out
  [ -f "$4/summary.json" ] && return 0
  local resume=()
  [ -d "$4" ] && resume=(--resume)
  [ -d "$4" ] || mkdir -p "$(dirname "$4")"
  if [ ${#resume[@]} -gt 0 ]; then
    PYTHONPATH="$TRAIN_TREE" nice -n 10 "${KFDQN[@]}" train --out "$4" --resume --quiet >/dev/null
  else
    PYTHONPATH="$TRAIN_TREE" nice -n 10 "${KFDQN[@]}" train --rules "$1" --episodes "$2" \
      --seed "$3" --out "$4" --quiet >/dev/null
  fi
}

for case in $CASES; do
  rules="$(rules_of "$case")"
  episodes="$(episodes_of "$case")"
  for seed in $SEEDS; do
    dir="$OUT_ROOT/$case/s$seed"
    train "$rules" "$episodes" "$seed" "$dir/first"
    for mode in $(modes_of "$case"); do
      out="$dir/distilled-$mode.kfr"
      flags=()
      [ "$mode" = new ] && flags=(--new-inputs)
      if [ ! -f "$dir/distill-$mode.json" ]; then
        PYTHONPATH="$TOOL_TREE" nice -n 10 "${KFDQN[@]}" distill "$dir/first" "${flags[@]}" --episodes "$TEST_EPISODES" \
          --max-rules "$(max_rules_of "$case")" \
          --out "$out" --json > "$dir/distill-$mode.json.tmp"
        mv "$dir/distill-$mode.json.tmp" "$dir/distill-$mode.json"
      fi
      # lint clean (warnings fail too), fmt round trip, what diff shows, play on the same seeds
      { tool lint --strict --env-from-header "$out" 2>&1; echo "exit $?"; } \
        > "$dir/lint-$mode.txt" || true
      cp "$out" "$dir/fmt-$mode.kfr"
      tool fmt "$dir/fmt-$mode.kfr" >/dev/null 2>&1
      tool diff "$out" "$dir/fmt-$mode.kfr" --format json > "$dir/fmt-diff-$mode.json"
      tool diff "$rules" "$out" > "$dir/diff-$mode.txt"
      first_seed="$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['return_seeds']['first'])" "$dir/distill-$mode.json")"
      [ -f "$dir/play-$mode.json" ] || tool play --rules "$out" --episodes "$TEST_EPISODES" \
        --seed "$first_seed" --json > "$dir/play-$mode.json"
    done
    if [ "${case%%-*}" = CartPole ]; then
      train "$dir/distilled-new.kfr" "$((episodes / 2))" "$seed" "$dir/second"
      for which in first second; do
        [ -f "$dir/eval-$which.json" ] || PYTHONPATH="$TRAIN_TREE" "${KFDQN[@]}" eval "$dir/$which" \
          --episodes "$TEST_EPISODES" --json > "$dir/eval-$which.json"
      done
    fi
  done
done

"${PYTHON:-.venv/bin/python}" benchmarks/distill_table.py --runs "$OUT_ROOT" --out "$RESULTS" \
  --seeds "$SEEDS" $CASES
