"""Reading finished run dirs back into figures: per run, then per algorithm over seeds."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kfdqn.bench.plan import RunJob
from kfdqn.bench.worker import read_json
from kfdqn.errors import KfdqnError
from kfdqn.metrics.episodes import success_rate_per_block
from kfdqn.metrics.log import has_success_signal, load_metrics
from kfdqn.metrics.presets import MetricSpec
from kfdqn.metrics.summary import evaluation_figures, over_seeds, training_figures
from kfdqn.rundir import METRICS_NAME, SUMMARY_NAME, TEST_NAME


@dataclass
class RunRecord:
    """One run as the report sees it."""

    job: RunJob
    status: str
    """"done", "failed" or "unfinished"."""
    log: list[dict[str, Any]] = field(default_factory=list)
    figures: dict[str, Any] = field(default_factory=dict)
    test_episodes: list[dict[str, Any]] = field(default_factory=list)
    error: str | None = None
    success_per_block: list[float] | None = None
    """Success rate of each block of `window` training episodes (Fig. 26's data)."""


def episodes_of_test(result: dict[str, Any]) -> list[dict[str, Any]]:
    """Per-episode dicts (`return`, `success`) of a test result: play_episodes gives
    them as `episodes`; evaluate() gives `returns` (and, if it has them, `successes`)."""
    episodes = result.get("episodes")
    if isinstance(episodes, list) and all(isinstance(e, dict) for e in episodes):
        return episodes
    returns = result.get("returns")
    if isinstance(returns, list):
        successes = result.get("successes")
        if not (isinstance(successes, list) and len(successes) == len(returns)):
            successes = [None] * len(returns)
        return [{"return": float(r), "success": s}
                for r, s in zip(returns, successes, strict=True)]
    return []


def collect_run(job: RunJob, spec: MetricSpec, error: str | None = None) -> RunRecord:
    """The run's figures; a run whose files cannot be read is reported as failed with
    the reason (one bad run dir must not sink the report of the others)."""
    try:
        return _collect_run(job, spec, error)
    except (KfdqnError, OSError, ValueError) as problem:
        reason = problem.message if isinstance(problem, KfdqnError) else str(problem)
        return RunRecord(job, "failed", error=f"cannot read the run: {reason}")


def _collect_run(job: RunJob, spec: MetricSpec, error: str | None) -> RunRecord:
    run_dir = Path(job.run_dir)
    if not (run_dir / SUMMARY_NAME).exists():
        return RunRecord(job, "failed" if error else "unfinished", error=error)
    log = load_metrics(run_dir / METRICS_NAME)
    figures = training_figures(log, spec)
    episodes: list[dict[str, Any]] = []
    if (run_dir / TEST_NAME).exists():
        result = read_json(run_dir / TEST_NAME).get("result", {})
        episodes = episodes_of_test(result)
        if episodes:
            figures.update(evaluation_figures(episodes, spec))
            if "test_success_rate" not in figures and result.get("success_rate") is not None:
                # evaluate() knew success per episode but did not list it
                figures["test_success_rate"] = float(result["success_rate"])
    status = "done" if (run_dir / TEST_NAME).exists() else ("failed" if error else "unfinished")
    blocks = None
    if log and (has_success_signal(log) or spec.success_return is not None):
        blocks = success_rate_per_block(log, spec.window, spec.success_return)
    return RunRecord(job, status, log=log, figures=figures, test_episodes=episodes,
                     error=error, success_per_block=blocks)


def group_by_label(records: Sequence[RunRecord]) -> dict[str, list[RunRecord]]:
    """Runs per algorithm / ablation label, in plan order, seeds ascending."""
    groups: dict[str, list[RunRecord]] = {}
    for record in records:
        groups.setdefault(record.job.label, []).append(record)
    for runs in groups.values():
        runs.sort(key=lambda r: r.job.seed)
    return groups


PAIRED_KEY = "test_share_kfdqn_higher"


def add_paired_test_figures(groups: dict[str, list[RunRecord]]) -> None:
    """Paper Fig. 23(b): on the same test episodes, the share where KFDQN's return is
    higher than this algorithm's. Runs of one seed test on the same env seed, and
    evaluate() resets once with it and runs on, so where only resets draw random
    numbers (CartPole, MountainCar) episode i starts from the same state for every
    trained algorithm of that seed. The rules alone play other seeds, so `knowledge`
    is not paired."""
    reference = {r.job.seed: r for r in groups.get("kfdqn", []) if r.test_episodes}
    for label, runs in groups.items():
        if label == "kfdqn":
            continue
        for record in runs:
            ours = reference.get(record.job.seed)
            if record.job.algo == "knowledge" or ours is None or not record.test_episodes:
                continue
            if len(ours.test_episodes) != len(record.test_episodes):
                continue
            kfdqn_N = np.asarray([e["return"] for e in ours.test_episodes], dtype=float)
            other_N = np.asarray([e["return"] for e in record.test_episodes], dtype=float)
            record.figures[PAIRED_KEY] = float((kfdqn_N > other_N).mean())


def aggregate_groups(groups: dict[str, list[RunRecord]]) -> dict[str, dict[str, Any]]:
    """Per label: the seeds that finished, those that did not, and every figure's
    spread over the finished seeds."""
    table = {}
    for label, runs in groups.items():
        finished = [r for r in runs if r.figures]
        table[label] = {
            "seeds": [r.job.seed for r in finished],
            "unfinished_seeds": [r.job.seed for r in runs if not r.figures],
            "figures": over_seeds([r.figures for r in finished]),
            "success_signal": any(has_success_signal(r.log) for r in finished),
        }
    return table
