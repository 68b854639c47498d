"""What a finished `kfdqn train` says at the end: what the run achieved beside the rules
alone, from the run's own metrics.jsonl, and the commands to go on with.

A KFDQN run's log says who acted in each episode (`controller`: "rules" in the guided
stage and whenever the rules were given an episode, "hybrid" or "q" otherwise; older
logs only have `stage`, "guided" meaning the rules acted). The rules' episodes are the
bar; each other controller is shown over its last LAST episodes (its most trained
ones), with the difference. A run without rules (dqn, …) shows its last episodes only:
it holds no episodes of the rules to compare with, and none are made up.
"""

from __future__ import annotations

import shlex
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from kfdqn.config.algorithms import needs_rules

LAST = 100
"""Episodes of each learning controller summarised (its last, most trained ones)."""


def _actor(record: dict[str, Any]) -> str:
    controller = record.get("controller")
    if controller:
        return str(controller)
    return "rules" if record.get("stage") == "guided" else "agent"


def _figures(records: Sequence[dict[str, Any]]) -> tuple[float, float | None]:
    """(mean return, success rate or None) of some episodes."""
    mean = sum(float(r["return"]) for r in records) / len(records)
    flags = [r["success"] for r in records if isinstance(r.get("success"), bool)]
    return mean, (sum(flags) / len(flags) if flags else None)


def _line(name: str, records: Sequence[dict[str, Any]], total: int,
          bar: float | None) -> str:
    mean, success = _figures(records)
    span = (f"{len(records)} episode{'s' * (len(records) != 1)}" if len(records) == total
            else f"last {len(records)} of {total} episodes")
    text = f"  {name:<11} mean return {mean:9.1f} over {span}"
    if success is not None:
        text += f", success {100 * success:.0f} %"
    if bar is not None:
        text += f"  ({mean - bar:+.1f} beside the rules)"
    return text


def outcome_lines(records: Sequence[dict[str, Any]], has_rules: bool) -> list[str]:
    """The comparison lines (possibly none) for a run's episode records."""
    if not records:
        return []
    by_actor: dict[str, list[dict[str, Any]]] = {}
    for record in records:
        by_actor.setdefault(_actor(record), []).append(record)
    rules = by_actor.pop("rules", []) if has_rules else []
    lines: list[str] = []
    bar = None
    if rules:
        lines.append(_line("rules alone", rules, len(rules), None))
        bar = _figures(rules)[0]
    for actor, episodes in by_actor.items():
        if not rules and len(by_actor) == 1 and len(episodes) <= LAST:
            break  # only the "done:" line's figures again
        lines.append(_line(actor, episodes[-LAST:], len(episodes), bar))
    if rules and not by_actor:
        lines.append("  every episode was the rules' (the guided stage); train longer, "
                     "or lower guided_episodes, to see the agent beside them")
    return lines


def next_commands(run_dir: Path, algo: str, env_is_code: bool) -> list[str]:
    """The commands to go on with: the greedy test, and for KFDQN what it learned."""
    run = shlex.quote(str(run_dir))
    trust = " --allow-import" if env_is_code else ""  # the run's config names code
    commands = [(f"kfdqn eval {run}{trust}", "greedy test episodes on unseen seeds")]
    if needs_rules(algo):  # a run with rules writes learned.kfr
        commands.append((f"kfdqn export {run} --diff", "the learned rules, and what changed"))
    width = max(len(command) for command, _ in commands)
    return [f"  {command:<{width}}  # {why}" for command, why in commands]
