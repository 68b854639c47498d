#!/usr/bin/env bash
# The edit loop: train with your rules, read what the agent learned, change one rule by
# hand, train again from your edited file, and compare the two versions.
#
#   examples/edit_loop.sh [WORK_DIR]        (default: runs/edit-loop; must not exist)
#
# EPISODES (default 60) sets the length of each training run; KFDQN names the command
# (default: kfdqn on PATH).
set -euo pipefail
KFDQN="${KFDQN:-kfdqn}"
EPISODES="${EPISODES:-60}"
root="$(cd "$(dirname "$0")/.." && pwd)"
work="${1:-runs/edit-loop}"
if [ -e "$work" ]; then
    echo "error: $work already exists; pass another directory" >&2
    exit 2
fi
mkdir -p "$work"
cp "$root/rules/cartpole.kfr" "$work/mine.kfr"

step() { printf '\n== %s\n' "$*" >&2; }

step "1. train KFDQN on CartPole with the shipped rules"
$KFDQN train --rules "$work/mine.kfr" --episodes "$EPISODES" --seed 0 --out "$work/run1" --quiet

step "2. export what it learned into the rule file (comments and layout kept)"
$KFDQN export "$work/run1" --out "$work/learned1.kfr"

step "3. which rules changed, and how"
$KFDQN diff "$work/mine.kfr" "$work/learned1.kfr"

step "4. hand-edit one rule: k3_cart_right_moving_right now pushes right"
# From the rule's name down to its THEN line: replace what follows THEN.
sed -E '/^rule k3_cart_right_moving_right:/,/THEN/ s/THEN .*/THEN move_right IS large  # hand edit/' \
    "$work/learned1.kfr" > "$work/edited.kfr"
grep -n -A3 '^rule k3_cart_right_moving_right:' "$work/edited.kfr" >&2

step "5. train again, starting from the edited file"
$KFDQN train --rules "$work/edited.kfr" --episodes "$EPISODES" --seed 1 --out "$work/run2" --quiet

step "6. export again"
$KFDQN export "$work/run2" --out "$work/learned2.kfr"

step "7. what the second run changed in the edited file (the hand edit is its starting point)"
$KFDQN diff "$work/edited.kfr" "$work/learned2.kfr"

step "8. the two learned versions side by side"
$KFDQN diff "$work/learned1.kfr" "$work/learned2.kfr"
echo "files in $work: mine.kfr learned1.kfr edited.kfr learned2.kfr (runs: run1 run2)" >&2
