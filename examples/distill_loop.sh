#!/usr/bin/env bash
# The distill loop: train with partial rules, let the trained agent teach rules back in
# your file's words, read and edit them, and train again from the distilled file.
#
#   examples/distill_loop.sh [WORK_DIR]        (default: runs/distill-loop; must not exist)
#
# EPISODES (default 300) sets the first training's length; the second trains half as
# long. KFDQN names the command (default: kfdqn on PATH). The benchmark's 300-episode
# CartPole-v1 trainings took 33-210 s each on two shared cores
# (benchmarks/results/distill/first-training-times.txt); distill a few seconds.
set -euo pipefail
KFDQN="${KFDQN:-kfdqn}"
EPISODES="${EPISODES:-300}"
root="$(cd "$(dirname "$0")/.." && pwd)"
work="${1:-runs/distill-loop}"
if [ -e "$work" ]; then
    echo "error: $work already exists; pass another directory" >&2
    exit 2
fi
mkdir -p "$work"
# Two rules on the pole's angular velocity: alone they score about 190 of 500.
cp "$root/benchmarks/knowledge/CartPole-v1/partial.kfr" "$work/mine.kfr"

step() { printf '\n== %s\n' "$*" >&2; }

step "1. train KFDQN on CartPole-v1 with the partial rules"
$KFDQN train --rules "$work/mine.kfr" --episodes "$EPISODES" --seed 0 --out "$work/run1" --quiet

step "2. distil: rules the agent teaches back, with new inputs over what the file never reads"
$KFDQN distill "$work/run1" --new-inputs --max-rules 14 --out "$work/distilled.kfr"

step "3. what distill suggested (new inputs, new rules; your rules as exported)"
$KFDQN diff "$work/mine.kfr" "$work/distilled.kfr"

step "4. read and edit: give the suggested inputs plain names"
# obs[2] is CartPole's pole angle, obs[1] the cart's velocity, obs[0] its position.
sed -E -e 's/\bobs_2\b/pole_angle/g' -e 's/\bobs_1\b/cart_velocity/g' \
    -e 's/\bobs_0\b/cart_position/g' "$work/distilled.kfr" > "$work/edited.kfr"
$KFDQN lint --strict --env-from-header "$work/edited.kfr"

step "5. the edited rules alone, before any training"
$KFDQN play --rules "$work/edited.kfr" --episodes 20 --seed 9000000

step "6. train again from the edited file, half as long"
$KFDQN train --rules "$work/edited.kfr" --episodes "$((EPISODES / 2))" --seed 0 \
    --out "$work/run2" --quiet

step "7. both trainings on the same test episodes"
$KFDQN eval "$work/run1" --episodes 20
$KFDQN eval "$work/run2" --episodes 20
echo "files in $work: mine.kfr distilled.kfr edited.kfr (runs: run1 run2)" >&2
